"""``vinescout detect ...`` commands (heavy imports happen inside the commands).

Bad input ends as one ``error: ...`` line and exit code 2 (:func:`_friendly`); skipped
annotations (``--skip-invalid``) as one counted ``warning: ...`` line each.
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import warnings
from enum import Enum
from pathlib import Path
from typing import Any, Callable, Iterator, List, Optional

import typer

from vinescout.detection.synth import SynthConfig
from vinescout.errors import VinescoutError
from vinescout.io import out_dir_option

app = typer.Typer(help="Pest detector: synthesize data, train, evaluate, export, run.", no_args_is_help=True)


class Split(str, Enum):
    all = "all"
    train = "train"
    test = "test"


class Recipe(str, Enum):
    paper = "paper"
    demo = "demo"


def _one_line(exc: BaseException) -> str:
    """An error as one line: an OSError by file and reason, others by their message."""
    if isinstance(exc, OSError) and exc.filename and exc.strerror:
        return f"{exc.filename}: {exc.strerror}"
    text = "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())
    return text or type(exc).__name__


def _ours(category: type[Warning]) -> bool:
    """A warning vinescout itself gives (skipped annotations, a batch larger than the data, ...)."""
    return issubclass(category, UserWarning) and category.__module__.startswith("vinescout.")


@contextlib.contextmanager
def _echo_dataset_warnings() -> Iterator[None]:
    """vinescout's own warnings (skipped annotations, training settings that do not do what
    they say, an unverifiable export) as ``warning: ...`` lines on stderr, when they happen
    (before the results they qualify); other warnings as usual."""
    from vinescout.detection.errors import DatasetWarning

    with warnings.catch_warnings():  # restores the filters and ``showwarning`` afterwards
        warnings.simplefilter("always", DatasetWarning)
        previous = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None) -> None:
            if _ours(category):
                typer.echo(f"warning: {message}", err=True)
            else:
                previous(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        yield


def _friendly(fn: Callable) -> Callable:
    """Known input errors (bad model, data, image or option) end with one clear line, exit 2."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            with _echo_dataset_warnings():
                return fn(*args, **kwargs)
        except (VinescoutError, OSError, ValueError) as exc:
            typer.echo(f"error: {_one_line(exc)}", err=True)
            raise typer.Exit(2) from exc

    return wrapper


def _number_in(lo: float, hi: float = math.inf, *, lo_open: bool = False) -> Callable:
    """An option callback refusing NaN, infinities and values outside [lo, hi] (or (lo, hi])."""

    def check(ctx: Any, param: Any, value: Optional[float]) -> Optional[float]:
        if value is None:
            return value
        if not math.isfinite(value) or value < lo or value > hi or (lo_open and value == lo):
            rng = f"{'above' if lo_open else 'at least'} {lo:g}" + (f" and at most {hi:g}" if hi < math.inf else "")
            raise typer.BadParameter(f"must be a finite number {rng}, got {value}", ctx=ctx, param=param)
        return value

    return check


def _check_wh(width: int, height: int) -> tuple[int, int]:
    from vinescout.detection.errors import ModelError, OptionError
    from vinescout.detection.model_format import check_input_wh

    try:
        return check_input_wh([width, height], "--width/--height")
    except ModelError as exc:
        raise OptionError(str(exc)) from None


def _echo_json(obj) -> None:
    typer.echo(json.dumps(obj, indent=2, allow_nan=False))


SKIP_HELP = "skip invalid annotations and images (counted per reason) instead of refusing the dataset"


@app.command()
@_friendly
def synth(
    n: int = typer.Option(100, "--n", min=1, help="number of images"),
    seed: int = typer.Option(0, "--seed", min=0),
    out: Path = typer.Option(..., "--out", callback=out_dir_option, help="output folder (images/ + annotations.json)"),
    width: int = typer.Option(320, "--width", min=32, max=4096),
    height: int = typer.Option(240, "--height", min=32, max=4096),
    photo_backgrounds: float = typer.Option(0.0, "--photo-backgrounds", callback=_number_in(0.0, 1.0),
                                            help="share of images on a crop of a real photo (scikit-image's "
                                                 "samples) instead of drawn leaves"),
    photo_empty: float = typer.Option(0.5, "--photo-empty", callback=_number_in(0.0, 1.0),
                                      help="share of the photo images with no beetle (negatives)"),
    photo_dir: Optional[Path] = typer.Option(None, "--photo-dir",
                                             help="folder of your own beetle-free photos (canopy, soil, sky) to use "
                                                  "instead of scikit-image's samples; needs --photo-backgrounds > 0"),
    empty: float = typer.Option(SynthConfig.empty_prob, "--empty", callback=_number_in(0.0, 1.0),
                                help="share of the drawn-leaf images with no beetle"),
    min_box_area: float = typer.Option(SynthConfig.min_area_frac, "--min-box-area",
                                       callback=_number_in(0.0, 1.0, lo_open=True),
                                       help="smallest beetle box as a share of the image area (0.01: the "
                                            "paper's smallest, ~28 px sides at 320x240)"),
    max_box_area: float = typer.Option(SynthConfig.max_area_frac, "--max-box-area",
                                       callback=_number_in(0.0, 1.0, lo_open=True),
                                       help="largest beetle box as a share of the image area; sizes are drawn "
                                            "log-uniformly between the two"),
    max_objects: int = typer.Option(SynthConfig.max_objects, "--max-objects", min=1, max=50,
                                    help="most beetles in one image"),
) -> None:
    """Synthetic beetles on vine leaves or real photos (test/demo data, not field images); COCO JSON."""
    from vinescout.detection.synth import generate

    cfg = SynthConfig(width=width, height=height, photo_prob=photo_backgrounds, photo_empty_prob=photo_empty,
                      photo_dir=str(photo_dir) if photo_dir is not None else None, empty_prob=empty,
                      min_area_frac=min_box_area, max_area_frac=max_box_area, max_objects=max_objects)
    path = generate(n, seed, out, cfg, progress=n >= 200)
    typer.echo(str(path))


@app.command()
@_friendly
def train(
    data: Path = typer.Option(..., "--data", help="COCO JSON / folder with annotations.json, YOLO or VOC folder"),
    out: Path = typer.Option(Path("runs/detector"), "--out", callback=out_dir_option,
                               help="training folder (config.json, log.csv, last.pt, model.pt, result.json)"),
    recipe: Recipe = typer.Option(Recipe.paper, "--recipe", help="paper (default: fine-tuning recipe) or demo (from scratch)"),
    epochs: Optional[int] = typer.Option(None, "--epochs", min=1),
    batch_size: Optional[int] = typer.Option(None, "--batch-size", min=2, help="images per step (at least 2: BatchNorm)"),
    lr: Optional[float] = typer.Option(None, "--lr", callback=_number_in(0.0, lo_open=True)),
    seed: Optional[int] = typer.Option(None, "--seed", min=0),
    device: Optional[str] = typer.Option(None, "--device", help="cpu or cuda"),
    threads: Optional[int] = typer.Option(None, "--threads", min=1),
    pretrained: Optional[Path] = typer.Option(None, "--pretrained", help="local torchvision SSDLite COCO checkpoint"),
    init: Optional[Path] = typer.Option(None, "--init", help="a vinescout model.pt to fine-tune (all its weights, "
                                        "class head included); use a lower --lr than from scratch"),
    val_every: Optional[int] = typer.Option(None, "--val-every", min=0),
    max_steps_per_epoch: Optional[int] = typer.Option(None, "--max-steps-per-epoch", min=1),
    resume: bool = typer.Option(False, "--resume", help="continue from OUT/last.pt"),
    skip_invalid: bool = typer.Option(False, "--skip-invalid", help=SKIP_HELP),
    empty_negatives: bool = typer.Option(True, "--empty-negatives/--no-empty-negatives",
                                         help="beetle-free images train the background (off: torchvision's SSD loss, "
                                              "which ignores them)"),
    anchors: Optional[str] = typer.Option(None, "--anchors", help="default-box scales: standard (SSDLite's, smallest "
                                          "box 64x48 px), small (16x12 px, for small beetles) or 7 numbers "
                                          "separated by commas"),
    progress: bool = typer.Option(True, "--progress/--no-progress"),
) -> None:
    """Train the detector; checkpoint each epoch, CSV log, --resume after an interruption."""
    from vinescout.detection.train import recipe as make_recipe
    from vinescout.detection.train import train as run_train

    cfg = make_recipe(recipe.value, data=str(data), out=str(out), epochs=epochs, batch_size=batch_size, lr=lr,
                      seed=seed, device=device, threads=threads, pretrained=str(pretrained) if pretrained else None,
                      init=str(init) if init else None, val_every=val_every,
                      max_steps_per_epoch=max_steps_per_epoch, skip_invalid=skip_invalid,
                      empty_negatives=empty_negatives, anchor_scales=anchors)
    res = run_train(cfg, resume=resume, progress=progress)
    typer.echo(json.dumps(res["final"]))


@app.command()
@_friendly
def info(
    json_out: bool = typer.Option(False, "--json", help="machine-readable output"),
    width: int = typer.Option(320, "--width"),
    height: int = typer.Option(240, "--height"),
) -> None:
    """Parameters and MACs (backbone + head): ours, and torchvision's COCO configuration.

    The 91-class configuration at 320x320 is what torchvision and the paper's Table 1 quote.
    """
    from vinescout.detection.model import model_info

    res = model_info(_check_wh(width, height))
    if json_out:
        _echo_json(res)
        return
    ref = res["coco_reference"]
    typer.echo(f"ours:  {res['num_classes']} classes + background at {width}x{height}: "
               f"{res['params'] / 1e6:.3f} M params, {res['macs'] / 1e6:.1f} M MACs")
    typer.echo(f"COCO:  91 labels at 320x320: {ref['params'] / 1e6:.3f} M params, {ref['macs'] / 1e6:.1f} M MACs "
               f"(torchvision publishes 3.44 M and 0.58 GFLOPS; the paper's Table 1 uses those)")
    typer.echo(_info_summary(res["num_classes"], width, height))


def _info_summary(num_classes: int, width: int, height: int) -> str:
    """What makes ours differ from the COCO configuration, for the input size asked."""
    labels = num_classes + 1
    pixels = width * height
    size = ("the same 320x320 pixels" if pixels == 320 * 320 else
            f"{width}x{height} pixels instead of 320x320 {'cut' if pixels < 320 * 320 else 'add'} MACs")
    return f"The class head has {labels} labels instead of 91; {size}."


def _load_predictor(model: str, threads: int):
    """(predict(samples) -> predictions, classes, description) for an ONNX file, a torch
    checkpoint or 'demo'; the description says which model runs."""
    from vinescout.detection.evaluate import predict_detector, predict_torch
    from vinescout.detection.runtime import Detector, resolve_model

    path = resolve_model(model)
    if path.suffix in (".pt", ".pth"):
        import torch

        from vinescout.detection.train import load_trained

        torch.set_num_threads(threads)
        m, classes, _ = load_trained(path)
        desc = {"model": str(path), "backend": "torch_fp32", "demo": False, "describe": f"{path} (torch fp32)"}
        return (lambda s: predict_torch(m, s)), classes, desc
    det = Detector(path, threads=threads)
    desc = {"model": str(path), "backend": f"ort_{det.precision}", "demo": det.is_demo, "describe": det.describe()}
    return (lambda s: predict_detector(det, s)), det.classes, desc


def _samples(data: Path, split_name: str, seed: int, classes, *, skip_invalid: bool):
    from vinescout.detection.datasets import read_dataset, select_split

    ds = read_dataset(data, classes=classes, skip_invalid=skip_invalid)
    return select_split(ds.samples, split_name, seed), ds


def _require_ground_truth(samples, data: Path, split_name: str) -> None:
    """mAP needs ground truth: without a single box it is undefined, so say so instead of printing -1."""
    from vinescout.detection.errors import DatasetError

    if not samples:
        raise DatasetError(f"{data}: the {split_name!r} split holds no image (try --split all)")
    if not any(len(s.boxes) for s in samples):
        raise DatasetError(f"{data}: no ground-truth box in the {split_name!r} split ({len(samples)} images): "
                           "mAP@0.5 is undefined; evaluate on annotated images")


def _no_gt_notes(res: dict, data: Path) -> None:
    for c in res.get("no_ground_truth", []):
        typer.echo(f"note: no ground truth for class {c} in {data}: its AP is undefined (n/a, null in JSON)", err=True)


@app.command("eval")
@_friendly
def eval_cmd(
    model: str = typer.Option("demo", "--model", help="ONNX file, torch model.pt, or 'demo' / 'demo-small' (the shipped models)"),
    data: Path = typer.Option(..., "--data", help="dataset folder or COCO JSON"),
    split_name: Split = typer.Option(Split.all, "--split", help="all | train | test (the deterministic 80/20 split)"),
    seed: int = typer.Option(0, "--seed", min=0, help="split seed"),
    out: Optional[Path] = typer.Option(None, "--out", callback=out_dir_option,
                                         help="folder for eval.json, table4.txt, PR and confusion plots"),
    threads: int = typer.Option(2, "--threads", min=1),
    skip_invalid: bool = typer.Option(False, "--skip-invalid", help=SKIP_HELP),
    json_out: bool = typer.Option(False, "--json"),
) -> None:
    """COCO mAP@0.5 overall, per class and per relative box size (paper Table 4 layout)."""
    from vinescout.detection.classes import CLASSES
    from vinescout.detection.datasets import summarize
    from vinescout.detection.evaluate import coco_map, confusion_matrix
    from vinescout.detection.outputs import check_targets, write_set
    from vinescout.detection.report import table4
    from vinescout.provenance import DETECTION_PACKAGES, run_record

    names = ("eval.json", "table4.txt", "pr_curves.png", "confusion.png")
    if out is not None:
        check_targets(out, names)
    predict, classes, desc = _load_predictor(model, threads)
    samples, ds = _samples(data, split_name.value, seed, classes or CLASSES, skip_invalid=skip_invalid)
    _require_ground_truth(samples, data, split_name.value)
    preds = predict(samples)
    res = coco_map(samples, preds, classes)
    cm = confusion_matrix(samples, preds, len(classes))
    issues = {"skipped": summarize(ds.issues), "count": len(ds.issues)}
    if out is not None:
        from vinescout.detection.datasets import provenance_input
        from vinescout.detection.plots import confusion_figure, pr_curves_figure
        from vinescout.io import figure_writer, json_writer, text_writer

        meta = run_record({"model": desc["model"], "backend": desc["backend"], "demo_model": desc["demo"],
                           "data": str(data), "split": split_name.value, "seed": seed, "threads": threads,
                           "skip_invalid": skip_invalid}, packages=DETECTION_PACKAGES,
                          inputs={"model": desc["model"]})
        meta["provenance"]["inputs"]["data"] = provenance_input(data, ds)
        write_set(out, dict(zip(names, (
            json_writer({**meta, "result": res, "confusion": cm.tolist(), "classes": list(classes),
                         "data_issues": issues}),
            text_writer(table4(res) + "\n"),
            figure_writer(pr_curves_figure(res)),
            figure_writer(confusion_figure(cm, classes))))))
    _no_gt_notes(res, data)
    if json_out:
        _echo_json({"map50": res["map50"], "per_class": res["per_class"], "per_size": res["per_size"],
                    "per_class_size": res["per_class_size"], "num_images": res["num_images"],
                    "no_ground_truth": res["no_ground_truth"], "data_issues": issues,
                    **{k: desc[k] for k in ("model", "backend", "demo")}})
    else:
        typer.echo(f"model: {desc['describe']}")
        typer.echo(f"{desc['backend']} on {len(samples)} images of {data}: mAP@0.5 = {res['map50']:.3f}")
        typer.echo(table4(res))


@app.command()
@_friendly
def export(
    model: Path = typer.Option(..., "--model", help="trained model.pt (or last.pt)"),
    calib: Path = typer.Option(..., "--calib", help="dataset whose training split calibrates int8"),
    out: Path = typer.Option(..., "--out", callback=out_dir_option,
                               help="folder for detector_{fp32,fp16,int8}.onnx"),
    calib_n: int = typer.Option(128, "--calib-n", min=1, help="number of calibration images"),
    seed: int = typer.Option(0, "--seed", min=0),
    per_channel: bool = typer.Option(True, "--per-channel/--per-tensor"),
    decompose_hardswish: bool = typer.Option(True, "--decompose-hardswish/--keep-hardswish"),
    pad_depthwise: bool = typer.Option(True, "--pad-depthwise/--no-pad-depthwise",
                                       help="zero channels up to a multiple of 16 for the fast int8 depthwise kernel"),
    float_stem_blocks: int = typer.Option(2, "--float-stem-blocks", min=0,
                                          help="leading backbone blocks kept float32 in detector_int8.onnx"),
    int8_all: bool = typer.Option(True, "--int8-all/--no-int8-all",
                                  help="also write detector_int8_all.onnx (every layer int8, no padding)"),
    skip_invalid: bool = typer.Option(False, "--skip-invalid", help=SKIP_HELP),
) -> None:
    """Export backbone + head to ONNX (float32), then float16 and static int8.

    The ONNX files, a copy of the model and export.json are written as one set: all or none.
    export.json records each file's sha256 (``sha256``), which `detect report` checks."""
    import shutil
    import tempfile

    import numpy as np

    from vinescout.detection.datasets import provenance_input
    from vinescout.detection.errors import DatasetError
    from vinescout.detection.export import export_names, write_exports
    from vinescout.detection.outputs import check_targets, move_writer, write_set
    from vinescout.detection.train import load_trained
    from vinescout.io import json_writer
    from vinescout.provenance import DETECTION_PACKAGES, file_sha256, run_record

    names = [*export_names(int8_all=int8_all), "model.pt", "export.json"]
    check_targets(out, names)
    m, classes, wh = load_trained(model)
    train_s, ds = _samples(calib, "train", seed, classes, skip_invalid=skip_invalid)
    if not train_s:
        raise DatasetError(f"{calib}: the training split holds no image to calibrate int8 with")
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(train_s), size=min(calib_n, len(train_s)), replace=False)
    images = [train_s[i].image for i in sorted(pick)]
    meta = run_record({"model": str(model), "calib": str(calib), "calib_n": len(images), "seed": seed,
                       "per_channel": per_channel, "decompose_hardswish": decompose_hardswish,
                       "pad_depthwise": pad_depthwise, "float_stem_blocks": float_stem_blocks, "int8_all": int8_all},
                      packages=DETECTION_PACKAGES, inputs={"model": model})
    meta["provenance"]["inputs"]["calib"] = provenance_input(calib, ds)
    with tempfile.TemporaryDirectory(prefix="vinescout-export-") as tmp:
        staged = write_exports(m, tmp, images, classes, wh, per_channel=per_channel,
                               decompose_hardswish=decompose_hardswish, pad_depthwise=pad_depthwise,
                               float_stem_blocks=float_stem_blocks, int8_all=int8_all)
        model_copy = Path(tmp) / "model.pt"
        shutil.copyfile(model, model_copy)  # hashed as copied, so the record is of the bytes written
        files = {k: out / f.name for k, f in staged.items()}
        sizes = {k: f.stat().st_size for k, f in staged.items()}
        meta["files"] = {k: {"path": str(files[k]), "bytes": sizes[k]} for k in files}
        # what `detect report` checks the folder against: a file of another export is refused
        meta["sha256"] = {f.name: file_sha256(f) for f in [*staged.values(), model_copy]}
        write_set(out, {**{f.name: move_writer(f) for f in [*staged.values(), model_copy]},
                        "export.json": json_writer(meta)},
                  optional=export_names(int8_all=True))  # a run without --int8-all drops an earlier one's
    for k, v in files.items():
        typer.echo(f"{k}: {v} ({sizes[k] / 1e6:.2f} MB)")


@app.command()
@_friendly
def predict(
    images: List[Path] = typer.Argument(..., help="image files"),
    out: Path = typer.Option(..., "--out", callback=out_dir_option,
                               help="folder for the drawn images and detections.json"),
    model: str = typer.Option("demo", "--model", help="ONNX file, 'demo' or 'demo-small' (synthetic-data weights, not for real fields)"),
    score: float = typer.Option(0.4, "--score", callback=_number_in(0.0, 1.0), help="score threshold"),
    threads: int = typer.Option(2, "--threads", min=1),
) -> None:
    """Detect beetles and draw the boxes; also writes detections.json (with the provenance:
    the model's and every image's content hash). The drawings and detections.json are
    written as one set, once every image is done: all or none."""
    from vinescout.detection.errors import OptionError
    from vinescout.detection.images import image_size
    from vinescout.detection.outputs import check_targets, write_set
    from vinescout.detection.plots import draw_detections
    from vinescout.detection.runtime import Detector, load_image
    from vinescout.io import json_writer
    from vinescout.provenance import DETECTION_PACKAGES, provenance

    drawn: dict[str, Path] = {}
    for p in images:
        name = f"{p.stem}_det.png"
        if drawn.setdefault(name, p) != p:
            raise OptionError(f"{drawn[name]} and {p} would both be drawn as {name} in --out; "
                              "give images with different file names")
    check_targets(out, [*drawn, "detections.json"])
    det = Detector(model, threads=threads, score_thresh=score)
    for p in images:
        image_size(p)  # every file is checked (exists, an image, within the pixel limit) before any output
    typer.echo(f"model: {det.describe()}")
    found = {}
    for p in drawn.values():
        found[p] = d = det.detect(load_image(p))
        typer.echo(f"{p}: " + (", ".join(f"{x['class']} {x['score']:.2f}" for x in d.to_list()) or "nothing"))
    inputs = {"model": det.path, **{f"image_{k}": p for k, p in enumerate(drawn.values(), start=1)}}
    writers = {name: (lambda t, p=p: draw_detections(load_image(p), found[p]).save(t, format="PNG"))
               for name, p in drawn.items()}
    writers["detections.json"] = json_writer({
        "model": str(det.path), "precision": det.precision, "demo_model": det.is_demo, "score_thresh": score,
        "detections": {str(p): d.to_list() for p, d in found.items()},
        "provenance": provenance(DETECTION_PACKAGES, inputs=inputs)})
    write_set(out, writers, optional=_earlier_drawings(out))


def _earlier_drawings(out: Path) -> list[str]:
    """The drawings an earlier ``detect predict`` into ``out`` recorded in its
    detections.json: those this run does not redraw are removed with the new set, so the
    folder never holds a drawing its detections.json does not list. Files it did not
    record (the user's own) are left alone, and so is everything when that detections.json
    is not one ``predict`` wrote."""
    try:
        earlier = json.loads((out / "detections.json").read_text(encoding="utf-8"))["detections"]
    except (OSError, ValueError, KeyError, TypeError):
        return []
    return [f"{Path(k).stem}_det.png" for k in earlier] if isinstance(earlier, dict) else []


@app.command()
@_friendly
def bench(
    model_dir: Optional[Path] = typer.Option(None, "--model-dir", help="folder from `detect export` (default: random weights)"),
    threads: int = typer.Option(2, "--threads", min=1),
    runs: int = typer.Option(50, "--runs", min=1),
    warmup: int = typer.Option(10, "--warmup", min=0),
    mode: str = typer.Option("latency", "--mode", help="latency: one frame, THREADS threads; "
                             "throughput: THREADS frames at once, one thread each"),
    json_out: bool = typer.Option(False, "--json"),
) -> None:
    """Frames per second at 320x240, batch 1: torch eager, ONNX Runtime fp32/fp16/int8."""
    from vinescout.detection.bench import MODES, benchmark

    if mode not in MODES:
        raise typer.BadParameter(f"--mode must be one of {', '.join(MODES)}, got {mode!r}")
    res = benchmark(model_dir, threads=threads, runs=runs, warmup=warmup, mode=mode)
    if json_out:
        _echo_json(res["fps"])
        return
    for k, v in res["detail"].items():
        typer.echo(f"{k:<13} {v['fps']:8.1f} fps  ({v['median_ms']:.2f} ms {'median' if mode == 'latency' else 'per frame and worker'})")
    typer.echo(f"int8 / fp32 (ORT) = {res['int8_over_fp32']:.2f}x  [{mode}, {threads} threads, backbone + head]")


@app.command()
@_friendly
def report(
    model_dir: Path = typer.Option(..., "--model-dir", help="folder from `detect export`"),
    data: Path = typer.Option(..., "--data", help="test set"),
    out: Optional[Path] = typer.Option(None, "--out", callback=out_dir_option,
                                         help="folder for deploy.json and table6.txt"),
    threads: int = typer.Option(2, "--threads", min=1),
    runs: int = typer.Option(50, "--runs", min=1),
    skip_invalid: bool = typer.Option(False, "--skip-invalid", help=SKIP_HELP),
    json_out: bool = typer.Option(False, "--json"),
) -> None:
    """Deployment table (paper Table 6 layout): weights, peak layer memory, latency, mAP.

    Latency: best of 3 interleaved rounds of RUNS frames per model, after all evaluations.
    The folder's files must be the ones its export.json records (size and sha256), so
    that the table describes one export."""
    from vinescout.detection.classes import CLASSES
    from vinescout.detection.datasets import provenance_input
    from vinescout.detection.outputs import check_targets, write_set
    from vinescout.detection.report import DEPLOY_PRECISIONS, check_export_record, deployment_rows, table6
    from vinescout.detection.runtime import Detector
    from vinescout.io import json_writer, text_writer
    from vinescout.provenance import DETECTION_PACKAGES, run_record

    names = ("deploy.json", "table6.txt")
    if out is not None:
        check_targets(out, names)
    check_export_record(model_dir)  # one export's files, not a mix: before any work
    classes = Detector(model_dir / "detector_fp32.onnx", threads=1).classes if \
        (model_dir / "detector_fp32.onnx").is_file() else CLASSES
    samples, ds = _samples(data, "all", 0, classes, skip_invalid=skip_invalid)
    _require_ground_truth(samples, data, "all")
    rows = deployment_rows(model_dir, samples, threads=threads, runs=runs, check_record=False)
    text = table6(rows)
    if out is not None:
        models = {f"model_{p}": model_dir / f"detector_{p}.onnx" for p in DEPLOY_PRECISIONS}
        meta = run_record({"model_dir": str(model_dir), "data": str(data), "threads": threads, "runs": runs},
                          packages=DETECTION_PACKAGES, inputs={k: f for k, f in models.items() if f.is_file()})
        meta["provenance"]["inputs"]["data"] = provenance_input(data, ds)
        write_set(out, dict(zip(names, (json_writer({**meta, "rows": rows}), text_writer(text + "\n")))))
    if json_out:
        _echo_json(rows)
    else:
        typer.echo(text)


@app.command()
@_friendly
def package(
    export_dir: Path = typer.Option(..., "--export-dir", help="folder from `detect export`"),
    report_json: Path = typer.Option(..., "--report", help="deploy.json from `detect report` on the unseen test set"),
    run_dir: Path = typer.Option(..., "--run", help="training folder (config.json, log.csv)"),
    out: Path = typer.Option(..., "--out", callback=out_dir_option, help="destination, e.g. src/vinescout/data"),
    note: str = typer.Option("synthetic-data weights: trained only on `vinescout detect synth` images; "
                             "not validated on real beetles", "--note"),
    false_alarms: Optional[Path] = typer.Option(None, "--false-alarms",
                                                help="JSON from benchmarks/false_alarms.py --out, kept in the metadata"),
    detectability: Optional[Path] = typer.Option(None, "--detectability",
                                                 help="JSON from benchmarks/detectability.py --out, kept in the metadata"),
    name: str = typer.Option("demo", "--name", help="which shipped model it becomes: demo or demo-small"),
) -> None:
    """Copy the int8 model as one of the package's shipped models with its metadata JSON."""
    from vinescout.detection.errors import OptionError
    from vinescout.detection.package import package_metadata
    from vinescout.detection.runtime import SHIPPED_MODELS, Detector
    from vinescout.detection.outputs import write_set
    from vinescout.io import json_writer

    if name not in SHIPPED_MODELS:
        raise OptionError(f"--name must be one of {', '.join(SHIPPED_MODELS)}, got {name!r}")
    file = SHIPPED_MODELS[name]
    src = export_dir / "detector_int8.onnx"
    Detector(src, threads=1)  # refuse a file that the runtime would refuse
    meta = package_metadata(export_dir, report_json, run_dir, note, false_alarms, file, detectability)
    model_bytes = src.read_bytes()
    meta_name = Path(file).with_suffix(".json").name
    write_set(out, {file: lambda p: p.write_bytes(model_bytes), meta_name: json_writer(meta)})
    typer.echo(f"{out / file} ({meta['bytes'] / 1e6:.2f} MB), {out / meta_name}")
