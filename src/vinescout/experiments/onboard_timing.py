"""The paper's onboard timing, reproduced on an emulated STM32F405 (``vinescout
reproduce onboard-timing``).

Every shared vector (``vinescout.onboard.vectors``) runs on QEMU's netduinoplus2 with
``-icount shift=0``: one instruction per virtual nanosecond, read from SysTick (168 MHz:
ticks / 0.168 = instructions). QEMU counts instructions, not cycles: at 168 MHz the time
is instructions x CPI / 168e6, and the Cortex-M4 needs about 1 cycle per instruction,
more with flash wait states (the STM32F405's ART accelerator hides most of them for
straight code) and for loads and float divisions. The reported ms are at 1 cycle per
instruction, a lower bound of the real time; ``CPI_RANGE`` gives the band. The results
of the emulated MCU are compared with the Python planner in float32 mode; the same vectors
run once more with a 4-ary open-list heap (``VS_HEAP_D=4``), a change of heap layout
measured against the binary heap.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from vinescout.onboard.build import RAM_BUDGET_BYTES, arm_build, run_qemu
from vinescout.onboard.vectors import (KIND_FRAME, OUT_DTYPE, Vector, all_vectors, differences, float64_agreement,
                                       from_output, pack, reference)

CLOCK_HZ = 168e6
TICKS_PER_INSTRUCTION = 0.168  # SysTick at 168 MHz over 1 ns per instruction
CPI_RANGE = (1.0, 1.3)
PAPER = {"max_ms": 170.0, "w_over_s_max": 12.0}


def run_on_mcu(vectors: list[Vector], defines: tuple[str, ...] = (), timeout_s: float = 600.0) -> tuple[np.ndarray, Any]:
    """The vectors' results from the emulated MCU, and the build that ran them."""
    build = arm_build(defines)
    with tempfile.TemporaryDirectory() as tmp:
        vin, vout = Path(tmp) / "vectors.bin", Path(tmp) / "results.bin"
        pack(vectors).tofile(vin)
        run_qemu(build.elf, vin, vout, timeout_s=timeout_s)
        out = np.fromfile(vout, dtype=OUT_DTYPE)
    if len(out) != len(vectors):
        raise RuntimeError(f"the MCU returned {len(out)} results for {len(vectors)} vectors")
    return out, build


def _ms(ticks: np.ndarray) -> np.ndarray:
    """ms at 168 MHz and 1 cycle per instruction; NaN where the clock wrapped."""
    t = ticks.astype(float)
    t[ticks == 0xFFFFFFFF] = np.nan
    return t / TICKS_PER_INSTRUCTION / CLOCK_HZ * 1e3


def _stats(x: np.ndarray) -> dict[str, float]:
    if not np.isfinite(x).any():
        return {"median_ms": None, "p95_ms": None, "max_ms": None}
    return {"median_ms": float(np.nanmedian(x)), "p95_ms": float(np.nanpercentile(x, 95)),
            "max_ms": float(np.nanmax(x))}


def _pair_ratio(vectors: list[Vector], total: np.ndarray) -> np.ndarray:
    """W / S time of the same input (vectors come as W, S pairs)."""
    r = []
    for i in range(0, len(vectors) - 1):
        a, b = vectors[i], vectors[i + 1]
        if a.metric == "W" and b.metric == "S" and a.name[:-1] == b.name[:-1]:
            r.append(total[i] / total[i + 1])
    return np.array(r)


def onboard_timing(vectors: list[Vector] | None = None, *, variant: bool = True) -> dict[str, Any]:
    """Run the vectors on the emulated MCU; the JSON record of the experiment."""
    vectors = all_vectors() if vectors is None else vectors
    out, build = run_on_mcu(vectors)
    refs = [reference(v) for v in vectors]
    diffs = [differences(from_output(o), r) for o, r in zip(out, refs)]
    identical = sum(not d for d in diffs)
    tmap, tsearch = _ms(out["ticks_map"]), _ms(out["ticks_search"])
    total = tmap + tsearch
    metric = np.array([v.metric for v in vectors])
    source = np.array([v.source for v in vectors])
    frames = np.array([int(v.record["kind"]) == KIND_FRAME for v in vectors])
    rec: dict[str, Any] = {"vectors": len(vectors), "identical": identical,
                           "different": [f"{v.name}: {'; '.join(d)}" for v, d in zip(vectors, diffs) if d]}
    for m in ("W", "S"):
        k = metric == m
        rec[m] = {**_stats(total[k]), "plans": int(k.sum()),
                  "search": _stats(tsearch[k]), "map": _stats(tmap[k & frames]),
                  "by_source": {s: _stats(total[k & (source == s)]) for s in ("fixture", "encounter", "edge")},
                  "expanded_median": float(np.median(out["expanded"][k])),
                  "open_peak_max": int(out["open_peak"][k].max())}
    ratio = _pair_ratio(vectors, total)
    ratio_search = _pair_ratio(vectors, tsearch)
    rec["w_over_s_max"] = float(np.nanmax(ratio)) if len(ratio) else None
    rec["w_over_s_median"] = float(np.nanmedian(ratio)) if len(ratio) else None
    rec["w_over_s_search_max"] = float(np.nanmax(ratio_search)) if len(ratio) else None
    rec["map_share"] = float(np.nansum(tmap[frames]) / np.nansum(total[frames]))
    rec["cpi_range"] = list(CPI_RANGE)
    rec["max_ms_at_cpi_high"] = float(np.nanmax(total) * CPI_RANGE[1])
    rec["clock_hz"] = CLOCK_HZ
    rec["build"] = {"flash_bytes": build.flash_bytes, "ram_bytes": build.ram_bytes,
                    "stack_bytes_bound": build.stack_bytes, "total_ram_bytes": build.total_ram_bytes,
                    "ram_budget_bytes": RAM_BUDGET_BYTES}
    rec["float64"] = float64_agreement(vectors, refs)
    rec["paper"] = PAPER
    rec["_per_vector"] = {"name": [v.name for v in vectors], "metric": metric.tolist(), "source": source.tolist(),
                          "map_ms": tmap.tolist(), "search_ms": tsearch.tolist(),
                          "expanded": out["expanded"].tolist()}
    if variant:
        out4, _ = run_on_mcu(vectors, ("VS_HEAP_D=4",))
        same = sum(not differences(from_output(o), r) for o, r in zip(out4, refs))
        s4 = _ms(out4["ticks_search"])
        rec["heap_d4"] = {"identical": same,
                          **{m: _stats(s4[metric == m]) for m in ("W", "S")},
                          "search_time_ratio_median": float(np.nanmedian(s4 / tsearch))}
    return rec


def timing_markdown(rec: dict[str, Any]) -> str:
    b = rec["build"]
    f64 = rec["float64"]
    lines = [
        "# Onboard A* timing on an emulated STM32F405 (QEMU netduinoplus2, -icount shift=0)",
        "",
        f"{rec['vectors']} vectors run on the emulated MCU; {rec['identical']} identical to the Python planner in "
        "float32 mode (classes, path cells, cost, destination, nodes expanded).",
        "",
        "Times are instructions counted by the emulator, converted at 168 MHz and 1 cycle per instruction "
        f"(a lower bound; at {CPI_RANGE[1]} cycles per instruction multiply by {CPI_RANGE[1]}). QEMU counts "
        "instructions, not cycles: flash wait states, load-use stalls and float divisions are not in it.",
        "",
        "| metric | plans | median ms | p95 ms | max ms | search median ms | map median ms | expanded (median) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for m in ("W", "S"):
        r = rec[m]
        lines.append(f"| {m} | {r['plans']} | {r['median_ms']:.3f} | {r['p95_ms']:.3f} | {r['max_ms']:.3f} | "
                     f"{r['search']['median_ms']:.3f} | {r['map']['median_ms']:.3f} | {r['expanded_median']:.0f} |")
    lines += [
        "",
        f"W/S time of the same input: median {rec['w_over_s_median']:.2f}x, max {rec['w_over_s_max']:.2f}x "
        f"(search alone: max {rec['w_over_s_search_max']:.2f}x). Map building is {100 * rec['map_share']:.0f} % "
        "of the time of a frame.",
        "",
        f"Paper: every plan < {PAPER['max_ms']:.0f} ms on the 168 MHz STM32, W up to {PAPER['w_over_s_max']:.0f}x S. "
        f"Here: max {max(rec['W']['max_ms'], rec['S']['max_ms']):.2f} ms at 1 CPI, "
        f"{rec['max_ms_at_cpi_high']:.2f} ms at {CPI_RANGE[1]} CPI.",
        "",
        "| per source | W median ms | W max ms | S median ms | S max ms |",
        "|---|---|---|---|---|",
    ]
    def ms(x: float | None) -> str:
        return "-" if x is None else f"{x:.3f}"

    for s in ("fixture", "encounter", "edge"):
        w, sm = rec["W"]["by_source"][s], rec["S"]["by_source"][s]
        lines.append(f"| {s} | {ms(w['median_ms'])} | {ms(w['max_ms'])} | {ms(sm['median_ms'])} | {ms(sm['max_ms'])} |")
    lines += [
        "",
        f"Build (arm-none-eabi-gcc -O2, Cortex-M4F): flash {b['flash_bytes']} B (code + tables), static RAM "
        f"{b['ram_bytes']} B (vs_work_t + vs_plan_t), stack <= {b['stack_bytes_bound']} B: "
        f"{b['total_ram_bytes']} B of the {b['ram_budget_bytes']} B budget.",
        "",
        f"Against the float64 planner: {f64['same_path']} same path, {f64['equal_cost_tie']} equal-cost ties, "
        f"{f64['different']} different (max relative cost difference {f64['max_cost_rel_diff']:.2g}; "
        f"{f64['maps_differ']} maps differ in some cell).",
    ]
    lines += [f"- {c}" for c in f64["cases"][:20]]
    if "heap_d4" in rec:
        h = rec["heap_d4"]
        lines += ["", f"4-ary open-list heap (VS_HEAP_D=4): {h['identical']} identical; search W median "
                      f"{h['W']['median_ms']:.3f} ms, S median {h['S']['median_ms']:.3f} ms; "
                      f"{h['search_time_ratio_median']:.2f}x the binary heap's search time (median)."]
    return "\n".join(lines) + "\n"


def timing_figure(rec: dict[str, Any]):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pv = rec["_per_vector"]
    metric, source = np.array(pv["metric"]), np.array(pv["source"])
    total = np.array(pv["map_ms"]) + np.array(pv["search_ms"])
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    data, labels = [], []
    for s in ("fixture", "encounter"):
        for m in ("W", "S"):
            data.append(total[(metric == m) & (source == s)])
            labels.append(f"{s}\n{m}")
    a.boxplot(data, tick_labels=labels)
    a.set_ylabel("ms per plan at 168 MHz, 1 cycle/instruction")
    a.set_title("emulated STM32F405 (this repository)")
    a.set_yscale("log")
    a.axhline(PAPER["max_ms"], color="r", ls="--", label=f"paper: < {PAPER['max_ms']:.0f} ms")
    a.legend(loc="center right")
    w, s = total[metric == "W"], total[metric == "S"]
    n = min(len(w), len(s))
    b.scatter(s[:n], w[:n], s=8)
    lim = [min(s.min(), w.min()) * 0.8, max(s.max(), w.max()) * 1.2]
    b.plot(lim, lim, "k:", label="W = S")
    b.plot(lim, [12 * x for x in lim], "r--", label="paper: W up to 12x S")
    b.set_xscale("log")
    b.set_yscale("log")
    b.set_xlim(lim)
    b.set_ylim(lim)
    b.set_xlabel("S ms")
    b.set_ylabel("W ms (same input)")
    b.legend()
    fig.tight_layout()
    return fig
