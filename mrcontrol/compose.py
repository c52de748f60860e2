"""Edit a loop: replace one of its blocks, or insert a block on one of its wires.

Both functions read the loop only through :func:`mrcontrol.wiring.connections` (the records of its
``connect_map``, ``input_map`` and ``output_map``, with their gains), edit those records and build a
new loop with :func:`control.interconnect`. They work on the loop of
:func:`~mrcontrol.closed_loop.build_loop` and on any loop a user wired with :func:`control.interconnect`.

* :func:`replace_block`: the same wiring, matched by signal label, around a new block in the old
  block's place in ``syslist`` (so the other blocks' states keep their place in the state vector).
* :func:`insert_block`: a block on the wire from an output signal to one or more inputs; the other
  readers of that signal keep reading it.

The new loop keeps the old one's name, ``dt``, input labels and output labels; its ``params`` are
python-control's default, the union of the subsystems' ``params``.
"""

from __future__ import annotations

from collections.abc import Sequence

import control
from control.iosys import common_timebase
from control.statesp import LinearICSystem

from .blocks.kernel import base_name
from .errors import ParameterError
from .scheduling import ordered
from .wiring import Connection, block_names, check_interconnection, connections

__all__ = ["insert_block", "replace_block"]

#: Kind of a record whose source is a block *input* that the loop exposes as one of its outputs.
_PROBE = "probe"




def _bases(labels):
    return list(dict.fromkeys(base_name(lbl) for lbl in labels))


def _check_block(block, what="block"):
    if not isinstance(block, control.InputOutputSystem):
        raise ParameterError(f"{what} = {type(block).__name__}: expected a control.InputOutputSystem "
                             "(a control.NonlinearIOSystem, say, made with control.nlsys)")


def _records(loop):
    """The loop's :func:`~mrcontrol.wiring.connections`, ends named by :func:`~mrcontrol.wiring.block_names`.

    Output records whose source is a block input get kind ``"probe"`` (the one kind the records here
    add to those of :class:`~mrcontrol.wiring.Connection`): python-control's maps hold such a source in
    a column of its own.
    """
    conns = connections(loop)
    index = {name: i for i, name in enumerate(conns.blocks)}
    n_out = sum(s.noutputs for s in loop.syslist)
    out, claimed = [], set()
    for c in conns:
        kind = c.kind
        if kind == "output":                 # which column of output_map: the block's output or input?
            src = index[c.source]
            sys, o = loop.syslist[src], loop.output_labels.index(c.destination_signal)
            cols = [(loop.output_offset[src] + sys.output_index[c.source_signal], "output")
                    if c.source_signal in sys.output_index else None,
                    (n_out + loop.input_offset[src] + sys.input_index[c.source_signal], _PROBE)
                    if c.source_signal in sys.input_index else None]
            col, kind = next(cc for cc in cols if cc and (o, cc[0]) not in claimed
                             and loop.output_map[o, cc[0]] == c.gain)
            claimed.add((o, col))
        out.append(c._replace(kind=kind))
    return out


def _rebuild(syslist, names, records, inputs, outputs, *, name, dt):
    """A new loop from ``syslist`` and records whose ends are block names (``names``, one per block).

    ``inputs`` and ``outputs`` are the loop's signal labels; an input record's ``source_signal`` and an
    output (or probe) record's ``destination_signal`` name one of them. Gains of connections and
    outputs go in the specs ``(subsystem, signal, gain)``; gains of inputs (``interconnect`` allows
    none) and probes (which it resolves by subsystem *name*) are written into the maps afterwards.
    """
    at = {block: i for i, block in enumerate(names)}
    records = [c._replace(source=at.get(c.source), destination=at.get(c.destination)) for c in records]
    wires, inplist, outlist = {}, [[] for _ in inputs], [[] for _ in outputs]
    for c in records:                        # from here on, the ends are syslist positions
        if c.kind == "connection":
            d_idx = syslist[c.destination].input_index[c.destination_signal]
            wires.setdefault((c.destination, d_idx), []).append(
                (c.source, syslist[c.source].output_index[c.source_signal], c.gain))
        elif c.kind == "input":
            inplist[inputs.index(c.source_signal)].append(
                (c.destination, syslist[c.destination].input_index[c.destination_signal]))
        elif c.kind == "output":
            outlist[outputs.index(c.destination_signal)].append(
                (c.source, syslist[c.source].output_index[c.source_signal], c.gain))
    connections_ = [[dst] + srcs for dst, srcs in wires.items()]
    loop = control.interconnect(list(syslist), connections=connections_, inplist=inplist, outlist=outlist,
                                inputs=list(inputs), outputs=list(outputs), params=None, dt=dt, name=name,
                                check_unused=False, warn_duplicate=False)
    patched = False
    n_out = sum(s.noutputs for s in loop.syslist)
    for c in records:
        if c.kind == "input" and c.gain != 1:
            row = loop.input_offset[c.destination] + syslist[c.destination].input_index[c.destination_signal]
            loop.input_map[row, inputs.index(c.source_signal)] = c.gain
            patched = True
        elif c.kind == _PROBE:
            col = n_out + loop.input_offset[c.source] + syslist[c.source].input_index[c.source_signal]
            loop.output_map[outputs.index(c.destination_signal), col] += c.gain
            patched = True
    if patched and isinstance(loop, LinearICSystem):    # its A, B, C, D were computed from the maps
        loop = LinearICSystem(loop, None, connection_type=loop.connection_type)
    return loop if isinstance(loop, LinearICSystem) else ordered(loop)


def _find_block(loop, name, what="name"):
    names = block_names(loop)
    if name not in names:
        raise ParameterError(f"{what} = {name!r}: the loop {loop.name!r} has no block of that name; its "
                             f"blocks are {', '.join(names)}")
    return names.index(name)


def _check_timebase(loop, block):
    try:
        common_timebase(loop.dt, block.dt)
    except ValueError:
        fix = (f"sample it first: mrcontrol.sampled({block.name}, {loop.dt})" if block.dt == 0 and block.dt is not True
               else f"give the block dt={loop.dt} or dt=None (static)")
        raise ParameterError(f"block {block.name!r}: dt = {block.dt} cannot join the loop {loop.name!r} "
                             f"with dt = {loop.dt}; {fix}") from None


def replace_block(loop: control.InterconnectedSystem, block: control.InputOutputSystem, *,
                  name: str | None = None) -> control.InterconnectedSystem:
    """The loop with one block replaced, all its wiring kept (matched by signal label, with its gain).

    Parameters
    ----------
    loop : control.InterconnectedSystem
        From :func:`~mrcontrol.closed_loop.build_loop` or :func:`control.interconnect`.
    block : control.InputOutputSystem
        The new block, normally a ``control.NonlinearIOSystem``. It must have every signal of the old
        block that the loop connects (inputs fed, outputs read, inputs exposed as loop outputs); any
        other input it has reads 0.
    name : str, optional
        The block to replace (as :func:`~mrcontrol.wiring.connections` names it). Default:
        ``block.name``.

    Returns
    -------
    control.InterconnectedSystem
        The new loop: the new block in the old one's place in ``syslist``, the loop's name, ``dt``,
        input and output labels; ``params`` the union of the subsystems' ``params``.

    Raises
    ------
    ParameterError
        No block is named ``name``; ``block`` lacks a connected signal of the old block; its name is
        another block's; its ``dt`` does not fit the loop's.

    Examples
    --------
    >>> import mrcontrol as mr
    >>> loop = mr.build_loop()
    >>> slow = mr.controller_block(mr.Controller(Gbar=0.0006), 1, 0.002)
    >>> new = replace_block(loop, slow)
    >>> new.syslist.index(slow), bool((new.connect_map == loop.connect_map).all())
    (5, True)
    """
    check_interconnection(loop)
    _check_block(block)
    name = block.name if name is None else name
    i = _find_block(loop, name)
    names = block_names(loop)
    others = [n for j, n in enumerate(names) if j != i]
    taken = set(others) | {s.name for j, s in enumerate(loop.syslist) if j != i}
    if block.name != loop.syslist[i].name and block.name in taken:
        raise ParameterError(f"block.name = {block.name!r}: another block of the loop has that name; give "
                             f"the new block a name not in {', '.join(others)}")
    _check_timebase(loop, block)
    records = _records(loop)
    missing = [c.destination_signal for c in records if c.destination == names[i] and c.destination_signal not in
               block.input_index]
    missing += [c.source_signal for c in records if c.source == names[i] and c.source_signal not in
                (block.input_index if c.kind == _PROBE else block.output_index)]
    if missing:
        raise ParameterError(f"block {block.name!r} lacks the signal(s) {', '.join(dict.fromkeys(missing))} "
                             f"that the loop connects on the old block {name!r}; give it those labels "
                             f"(it has inputs {block.input_labels}, outputs {block.output_labels})")
    syslist = list(loop.syslist)
    syslist[i] = block
    return _rebuild(syslist, names, records, list(loop.input_labels), list(loop.output_labels),
                    name=loop.name, dt=loop.dt)


def _signal_labels(labels, signal, what, owner, shown=None):
    """The labels ``signal`` names among ``labels``: itself, or the vector ``signal[0]``, ``signal[1]``…

    ``shown`` is the value the error message quotes (default ``signal``)."""
    if signal in labels:
        return [signal]
    found = [lbl for lbl in labels if base_name(lbl) == signal and lbl != signal]
    if not found:
        raise ParameterError(f"{what} = {shown or repr(signal)}: {owner} has no such signal; it has "
                             f"{', '.join(_bases(labels)) or 'none'} ({', '.join(labels) or 'no labels'})")
    return found


def _split(spec, what):
    if not isinstance(spec, str) or spec.count(".") != 1 or "" in spec.split("."):
        raise ParameterError(f"{what} = {spec!r}: expected 'block.signal', e.g. 'sat.u_sat' or 'plant.u[0]'")
    return spec.split(".")


def _port(block, base, labels, what):
    """The block's labels for the base name ``base`` (default: its only base name)."""
    if base is None:
        bases = _bases(labels)
        if not bases:
            raise ParameterError(f"block {block.name!r}: has no {what}s; a block inserted on a wire needs one")
        if len(bases) != 1:
            raise ParameterError(f"{what} = None: block {block.name!r} has the {what}s {', '.join(bases)}; "
                                 f"name the one to use, e.g. {what}={bases[0]!r}")
        base = bases[0]
    return _signal_labels(labels, base, what, f"block {block.name!r}")


def _sink_wires(loop, records, sinks, src, src_labels):
    """Per sink label, the indices of the records feeding it from the source, with their position k."""
    names = block_names(loop)
    found = []
    for sink in sinks:
        blk, sig = _split(sink, "sink")
        d = _find_block(loop, blk, "sink block")
        for lbl in _signal_labels(loop.syslist[d].input_labels, sig, "sink", f"block {blk!r}", repr(sink)):
            feeds = [(r, c) for r, c in enumerate(records)
                     if c.kind in ("connection", "input") and c.destination == names[d] and c.destination_signal == lbl]
            hits = [(r, src_labels.index(c.source_signal)) for r, c in feeds
                    if c.source == names[src] and c.source_signal in src_labels]
            if not hits:
                reads = ", ".join(f"{'input ' if c.source is None else c.source + '.'}{c.source_signal}"
                                  for _, c in feeds) or "nothing"
                raise ParameterError(f"sink = {blk}.{lbl}: it does not read {names[src]}."
                                     f"{'/'.join(src_labels)} in the loop {loop.name!r} (it reads {reads}); "
                                     "insert the block on a wire the loop has (see mrcontrol.connections)")
            found += hits
    return found


def insert_block(loop: control.InterconnectedSystem, block: control.InputOutputSystem, source: str,
                 sink: str | Sequence[str], *, input: str | None = None, output: str | None = None,
                 expose: bool = False) -> control.InterconnectedSystem:
    """The loop with ``block`` inserted on the wire from the output ``source`` to the input(s) ``sink``.

    The block's input ``input`` receives the source's signals (gain 1); the sink inputs that read them
    read the block's output ``output`` instead, with the gains they had. Other readers of the source
    (other blocks, the loop's outputs) keep reading it.

    Parameters
    ----------
    loop : control.InterconnectedSystem
    block : control.InputOutputSystem
        Its name must not be a block name of the loop.
    source : str
        ``"block.signal"``: a vector output by its base name (``"sat.u_sat"`` is ``u_sat[0]``,
        ``u_sat[1]``, ...) or one label (``"sat.u_sat[1]"``).
    sink : str or list of str
        Input(s) reading ``source``, in the same forms (``"plant.u"``).
    input, output : str, optional
        The block's input and output base names (or labels) to use; default its only one. Each must be
        as wide as ``source``.
    expose : bool
        Also make every output of the block an output of the loop, under its own label (``u_c[0]``),
        so that ``control.input_output_response`` and the batched runner record it.

    Returns
    -------
    control.InterconnectedSystem
        The new loop, ``block`` right after the source's block in ``syslist``.

    Raises
    ------
    ParameterError
        Unknown block or signal names; the sink does not read the source; widths differ; the block's
        name is taken; its ``dt`` does not fit the loop's; an exposed label is already a loop output.

    Examples
    --------
    >>> import control, mrcontrol as mr
    >>> coil = control.nlsys(None, lambda t, x, u, p: 2 * u, inputs=["u[0]"], outputs=["u_c[0]"],
    ...                      name="coil", dt=None)
    >>> new = insert_block(mr.build_loop(), coil, "sat.u_sat", "plant.u")
    >>> [str(c) for c in mr.connections(new) if "coil" in (c.source, c.destination)]
    ['sat.u_sat[0] -> coil.u[0]', 'coil.u_c[0] -> plant.u[0]']
    """
    check_interconnection(loop)
    _check_block(block)
    names = block_names(loop)
    if block.name in names:
        raise ParameterError(f"block.name = {block.name!r}: the loop already has a block of that name; "
                             f"rename it (e.g. block.copy(name=...)) to one not in {', '.join(names)}")
    _check_timebase(loop, block)
    blk, sig = _split(source, "source")
    s = _find_block(loop, blk, "source block")
    src_labels = _signal_labels(loop.syslist[s].output_labels, sig, "source", f"block {blk!r} (outputs)",
                                repr(source))
    ins = _port(block, input, block.input_labels, "input")
    outs = _port(block, output, block.output_labels, "output")
    for what, labels in (("input", ins), ("output", outs)):
        if len(labels) != len(src_labels):
            raise ParameterError(f"{what} = {_bases(labels)[0]!r}: block {block.name!r} has {len(labels)} "
                                 f"such signal(s), the source {source!r} has {len(src_labels)}; the widths "
                                 "must agree")
    sinks = [sink] if isinstance(sink, str) else list(sink) if isinstance(sink, (list, tuple)) else None
    if not sinks:
        raise ParameterError(f"sink = {sink!r}: name at least one input that reads {source!r}, as 'plant.u' "
                             "or a list of such strings")
    records = _records(loop)
    hits = _sink_wires(loop, records, sinks, s, src_labels)
    new = list(records)
    for r, k in hits:
        new[r] = new[r]._replace(source=block.name, source_signal=outs[k])
    new += [Connection(names[s], lbl, block.name, ins[k], 1.0) for k, lbl in enumerate(src_labels)]
    outputs = list(loop.output_labels)
    if expose:
        taken = sorted(set(block.output_labels) & set(outputs))
        if taken:
            raise ParameterError(f"expose=True: block {block.name!r}'s output(s) {', '.join(taken)} are already "
                                 "outputs of the loop; rename the block's outputs")
        new += [Connection(block.name, lbl, None, lbl, 1.0, "output") for lbl in block.output_labels]
        outputs += list(block.output_labels)
    syslist = list(loop.syslist)
    syslist.insert(s + 1, block)
    names.insert(s + 1, block.name)
    return _rebuild(syslist, names, new, list(loop.input_labels), outputs, name=loop.name, dt=loop.dt)
