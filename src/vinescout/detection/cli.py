"""``vinescout detect ...`` commands (heavy imports happen inside the commands)."""

import typer

app = typer.Typer(help="Pest detector: synthesize data, train, evaluate, export, run.", no_args_is_help=True)
