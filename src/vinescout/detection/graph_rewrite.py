"""Exact rewrites of the exported ONNX graph that let ONNX Runtime's CPU kernels run it faster.

Each rewrite computes the same function as the graph it is given (up to float rounding;
the tests compare outputs before and after). Why each one pays on ONNX Runtime's x86 CPU
provider is measured in ``docs/detection.md`` ("What stops int8"):

* :func:`fold_input_scale` - the ``/ std`` of the input normalisation moves into the first
  convolution's weights (one element-wise pass less, every precision).
* :func:`decompose_hard_activations` - HardSwish / HardSigmoid become Add, Clip, Mul, which
  have int8 kernels; ONNX Runtime has none for the hard activations.
* :func:`fold_constant_add_into_bias` - ``Conv -> Add(3)`` (the squeeze-excite HardSigmoid)
  becomes a bias change.
* :func:`pad_depthwise_channels` - depthwise convolutions get zero channels up to a
  multiple of 16, the channel alignment of the fast symmetric int8 depthwise kernel.
"""

from __future__ import annotations

import numpy as np

_LINEAR_PASS = {"GlobalAveragePool", "AveragePool", "MaxPool", "Relu", "Reshape", "Flatten", "Transpose", "Squeeze",
                "Unsqueeze", "Identity"}
# element-wise activations with f(0) == 0 or a finite f(0) that a zero weight removes downstream
_CHANNELWISE = {"Relu", "Clip", "HardSwish", "HardSigmoid", "GlobalAveragePool"}


def name_nodes(graph) -> None:
    """Give every unnamed node a unique name (quantizer exclusions work by name)."""
    used = {n.name for n in graph.node if n.name}
    for i, n in enumerate(graph.node):
        if not n.name:
            name = f"{n.op_type}_{i}"
            while name in used:
                name += "_"
            n.name = name
            used.add(name)


def producers(graph) -> dict:
    return {o: n for n in graph.node for o in n.output}


def consumers(graph) -> dict[str, list]:
    out: dict[str, list] = {}
    for n in graph.node:
        for i, t in enumerate(n.input):
            out.setdefault(t, []).append((n, i))
    return out


def constant_value(graph, name: str) -> np.ndarray | None:
    """The value of an initializer or a Constant node's output, else None."""
    from onnx import numpy_helper

    for t in graph.initializer:
        if t.name == name:
            return numpy_helper.to_array(t)
    for n in graph.node:
        if n.op_type == "Constant" and n.output[0] == name:
            for a in n.attribute:
                if a.name == "value":
                    return numpy_helper.to_array(a.t)
    return None


def ancestors(graph, tensor: str) -> set[str]:
    """Names of the nodes ``tensor`` depends on (``name_nodes`` first)."""
    prod = producers(graph)
    out: set[str] = set()
    stack = [tensor]
    while stack:
        n = prod.get(stack.pop())
        if n is None or n.name in out:
            continue
        out.add(n.name)
        stack.extend(n.input)
    return out


def _attr(node, name: str, default=None):
    from onnx import helper

    for a in node.attribute:
        if a.name == name:
            return helper.get_attribute_value(a)
    return default


def _set_init(graph, name: str, arr: np.ndarray) -> None:
    from onnx import numpy_helper

    for t in graph.initializer:
        if t.name == name:
            t.CopyFrom(numpy_helper.from_array(arr, name))
            return
    raise KeyError(name)


def _init_array(graph, name: str) -> np.ndarray | None:
    from onnx import numpy_helper

    for t in graph.initializer:
        if t.name == name:
            return numpy_helper.to_array(t)
    return None


def _rewire(graph, old: str, new: str) -> None:
    for m in graph.node:
        for i, t in enumerate(m.input):
            if t == old:
                m.input[i] = new


def fold_input_scale(model) -> int:
    """``Conv(Div(x, s))`` -> ``Conv'(x)`` with the weights divided by ``s`` per input channel.

    Exact including the zero padding, since ``0 / s == 0``. Applies where the Div's
    divisor is a constant scalar or per-channel vector and its only consumer is the data
    input of a group-1 Conv whose weights no other node reads.
    """
    g = model.graph
    cons = consumers(g)
    outputs = {o.name for o in g.output}
    for n in list(g.node):
        if n.op_type != "Div" or n.output[0] in outputs:
            continue
        s = constant_value(g, n.input[1])
        users = cons.get(n.output[0], [])
        if s is None or len(users) != 1 or users[0][0].op_type != "Conv" or users[0][1] != 0:
            continue
        conv = users[0][0]
        w = _init_array(g, conv.input[1])
        if w is None or _attr(conv, "group", 1) != 1 or len(cons[conv.input[1]]) != 1:
            continue
        s = s.reshape(-1).astype(np.float32)
        if s.size not in (1, w.shape[1]):
            continue
        _set_init(g, conv.input[1], (w / s.reshape(1, -1, 1, 1)).astype(np.float32))
        conv.input[0] = n.input[0]
        g.node.remove(n)
        _drop_unused_constants(g)
        return 1
    return 0


def _drop_unused_constants(graph) -> None:
    used = {t for n in graph.node for t in n.input} | {o.name for o in graph.output}
    for n in [n for n in graph.node if n.op_type == "Constant" and n.output[0] not in used]:
        graph.node.remove(n)


def decompose_hard_activations(model, *, fold_scale: bool = True, keep: frozenset[str] | set[str] = frozenset()):
    """Replace HardSwish / HardSigmoid nodes with Add, Clip, Mul (quantizable) equivalents.

    ``fold_scale``: the ``/ 6`` of each decomposed activation is moved into the weights of
    the convolutions downstream (every path to them is linear: pooling, ReLU, products
    with an unscaled tensor), which removes half of the element-wise products.
    ``keep``: names of nodes to leave as they are (a part of the graph that stays float,
    where ONNX Runtime fuses HardSwish into the convolution for free).
    """
    import onnx
    from onnx import helper, numpy_helper

    g = model.graph
    consts = {"vs_three": 3.0, "vs_zero": 0.0, "vs_six": 6.0, "vs_sixth": 1.0 / 6.0}
    names = {i.name for i in g.initializer}
    for k, v in consts.items():
        if k not in names:
            g.initializer.append(numpy_helper.from_array(np.array(v, dtype=np.float32), k))
    new_nodes = []
    for n in g.node:
        if n.name and n.name in keep:
            new_nodes.append(n)
            continue
        if n.op_type == "HardSigmoid":
            attrs = {a.name: helper.get_attribute_value(a) for a in n.attribute}
            if abs(attrs.get("alpha", 0.2) - 1 / 6) > 1e-6 or abs(attrs.get("beta", 0.5) - 0.5) > 1e-6:
                new_nodes.append(n)  # not the MobileNet variant; keep as is
                continue
        if n.op_type in ("HardSwish", "HardSigmoid"):
            x, y = n.input[0], n.output[0]
            p = n.name or y
            new_nodes += [helper.make_node("Add", [x, "vs_three"], [p + "_p3"], name=p + "_add"),
                          helper.make_node("Clip", [p + "_p3", "vs_zero", "vs_six"], [p + "_r6"], name=p + "_clip")]
            if n.op_type == "HardSwish":
                new_nodes += [helper.make_node("Mul", [x, p + "_r6"], [p + "_xr"], name=p + "_mul"),
                              helper.make_node("Mul", [p + "_xr", "vs_sixth"], [y], name=p + "_div")]
            else:
                new_nodes.append(helper.make_node("Mul", [p + "_r6", "vs_sixth"], [y], name=p + "_div"))
        else:
            new_nodes.append(n)
    del g.node[:]
    g.node.extend(new_nodes)
    if fold_scale:
        _unshare_conv_params(g)
        _fold_sixths(model)
    _drop_unused_initializers(g, set(consts))
    onnx.checker.check_model(model)
    return model


def _drop_unused_initializers(graph, names: set[str] | None = None) -> None:
    """Remove initializers no node reads (only those in ``names`` when given)."""
    used = {t for n in graph.node for t in n.input}
    for t in [t for t in graph.initializer if t.name not in used and (names is None or t.name in names)]:
        graph.initializer.remove(t)


def _downstream_convs(g, tensor: str) -> list | None:
    """Conv weights that absorb a constant factor on ``tensor``, or None if some path is
    not linear up to a Conv (then the factor must stay explicit)."""
    cons = consumers(g)
    outputs = {o.name for o in g.output}
    inits = {t.name for t in g.initializer}
    plan, stack, seen = [], [tensor], set()
    while stack:
        t = stack.pop()
        if t in outputs:
            return None
        for n, i in cons.get(t, []):
            key = (n.name, i)
            if key in seen:
                return None
            seen.add(key)
            if n.op_type == "Conv" and i == 0:
                w = n.input[1]
                if w not in inits or len(cons.get(w, [])) != 1:
                    return None
                plan.append(w)
            elif n.op_type in _LINEAR_PASS and i == 0:
                stack.append(n.output[0])
            elif n.op_type == "Mul" and n.input[0] != n.input[1]:
                stack.append(n.output[0])
            else:
                return None
    return plan


def _fold_sixths(model) -> int:
    """Remove ``Mul(t, 1/6)`` nodes whose factor can live in downstream Conv weights."""
    g = model.graph
    folded = 0
    while True:
        for n in g.node:
            if n.op_type == "Mul" and n.input[1] == "vs_sixth":
                plan = _downstream_convs(g, n.output[0])
                if plan is not None:
                    break
        else:
            return folded
        for w in plan:
            _set_init(g, w, (_init_array(g, w) * np.float32(1.0 / 6.0)).astype(np.float32))
        g.node.remove(n)
        _rewire(g, n.output[0], n.input[0])
        folded += 1


def fold_constant_add_into_bias(model) -> int:
    """``Add(Conv(x), c)`` with a scalar ``c`` -> the Conv with ``bias + c``.

    After :func:`decompose_hard_activations` this removes the ``+ 3`` of every
    squeeze-excite HardSigmoid (its Conv output has no other reader); the Clip that
    follows is then absorbed by the quantized Conv's output range.
    """
    g = model.graph
    _unshare_conv_params(g)
    prod, cons = producers(g), consumers(g)
    outputs = {o.name for o in g.output}
    folded = 0
    for n in list(g.node):
        if n.op_type != "Add":
            continue
        c = constant_value(g, n.input[1])
        p = prod.get(n.input[0])
        if c is None or c.size != 1 or p is None or p.op_type != "Conv" or len(p.input) < 3:
            continue
        if n.input[0] in outputs or len(cons[n.input[0]]) != 1 or len(cons.get(p.input[2], [])) != 1:
            continue
        b = _init_array(g, p.input[2])
        if b is None:
            continue
        _set_init(g, p.input[2], (b + np.float32(c.reshape(()))).astype(np.float32))
        g.node.remove(n)
        _rewire(g, n.output[0], n.input[0])
        folded += 1
    return folded


def _is_depthwise(g, n) -> bool:
    if n.op_type != "Conv":
        return False
    w = _init_array(g, n.input[1])
    return w is not None and w.shape[1] == 1 and _attr(n, "group", 1) == w.shape[0] > 1


def _depthwise_region(g, dw, prod, cons) -> tuple[list, set] | None:
    """The tensors that carry ``dw``'s channels, and the (initializer, axis) pairs to pad,
    or None when the channels reach an op this rewrite does not know."""
    outputs = {o.name for o in g.output}
    seen: set[str] = set()
    stack = [dw.input[0], dw.output[0]]
    pads: list[tuple[str, int]] = []
    dws: set[str] = set()
    while stack:
        t = stack.pop()
        if t in seen:
            continue
        if t in outputs or _init_array(g, t) is not None:
            return None
        seen.add(t)
        p = prod.get(t)
        if p is None:
            return None
        if _is_depthwise(g, p):
            dws.add(p.name)
            stack.append(p.input[0])
        elif p.op_type == "Conv":
            if _attr(p, "group", 1) != 1:
                return None
            pads += [(p.input[1], 0)] + ([(p.input[2], 0)] if len(p.input) > 2 else [])
        elif p.op_type in _CHANNELWISE or p.op_type == "Mul":
            stack += [i for i in p.input if constant_value(g, i) is None]
        else:
            return None
        for n, i in cons.get(t, []):
            if _is_depthwise(g, n):
                dws.add(n.name)
                stack.append(n.output[0])
            elif n.op_type == "Conv" and i == 0:
                if _attr(n, "group", 1) != 1:
                    return None
                pads.append((n.input[1], 1))
            elif n.op_type in _CHANNELWISE and i == 0:
                stack.append(n.output[0])
            elif n.op_type == "Mul":
                stack += [x for x in n.input if constant_value(g, x) is None] + [n.output[0]]
            else:
                return None
    for n in g.node:
        if n.name in dws:
            pads += [(n.input[1], 0)] + ([(n.input[2], 0)] if len(n.input) > 2 else [])
    return sorted(set(pads)), dws


def _unshare_conv_params(graph) -> None:
    """Give every Conv its own weight and bias initializers (the exporter shares equal
    tensors, directly or through Identity nodes), so padding one Conv never pads another's."""
    from onnx import numpy_helper

    name_nodes(graph)
    prod = producers(graph)
    cons = consumers(graph)
    for n in graph.node:
        if n.op_type != "Conv":
            continue
        for idx in range(1, len(n.input)):
            t = n.input[idx]
            src = t
            while src in prod and prod[src].op_type == "Identity":
                src = prod[src].input[0]
            arr = _init_array(graph, src)
            if arr is None or (src == t and len(cons.get(t, [])) == 1):
                continue
            name = f"{n.name}/param{idx}"
            graph.initializer.append(numpy_helper.from_array(arr.copy(), name))
            n.input[idx] = name
    used = {t for n in graph.node for t in n.input}
    for n in [n for n in graph.node if n.op_type == "Identity" and n.output[0] not in used
              and n.output[0] not in {o.name for o in graph.output}]:
        graph.node.remove(n)
    _drop_unused_initializers(graph)


def pad_depthwise_channels(model, align: int = 16) -> int:
    """Give every depthwise convolution a multiple of ``align`` channels by adding zero channels.

    The extra channels are produced by zero weights and zero bias (so they hold 0, or a
    constant such as HardSigmoid(0) = 0.5 that only ever multiplies a zero channel), and
    every convolution reading them gets zero weights for them, so the outputs are
    unchanged. ONNX Runtime's symmetric int8 depthwise kernel needs the channel count to
    be a multiple of 16; with 72, 120, 184 or 200 channels it falls back to a kernel
    several times slower. Returns the number of depthwise convolutions padded.
    """
    import onnx

    g = model.graph
    name_nodes(g)
    _unshare_conv_params(g)
    padded = 0
    done: set[str] = set()
    for dw in list(g.node):
        if dw.name in done or not _is_depthwise(g, dw):
            continue
        c = _init_array(g, dw.input[1]).shape[0]
        extra = (-c) % align
        if extra == 0:
            continue
        region = _depthwise_region(g, dw, producers(g), consumers(g))
        if region is None:
            continue
        pads, dws = region
        for name, axis in pads:
            arr = _init_array(g, name)
            width = [(0, 0)] * arr.ndim
            width[axis] = (0, extra)
            _set_init(g, name, np.pad(arr, width))
        for n in g.node:
            if n.name in dws:
                for a in n.attribute:
                    if a.name == "group":
                        a.i += extra
        done |= dws
        padded += len(dws)
    if padded:
        del g.value_info[:]  # channel counts changed; let shape inference redo them
        model.CopyFrom(onnx.shape_inference.infer_shapes(model))
    onnx.checker.check_model(model)
    return padded
