"""The connection model of a loop: who feeds each block input, read from the interconnection's maps.

Everything here reads a :class:`control.InterconnectedSystem` only through its ``syslist``, its
``connect_map``, ``input_map`` and ``output_map`` and its signal labels: the matrices the simulation
itself uses. It therefore describes any loop, the one :func:`~mrcontrol.closed_loop.build_loop` builds or
one a user wires with :func:`control.interconnect`. (python-control's ``connection_table`` matches
signals by name instead, so for Fig. 3-1 it shows ``ctrl.u`` going to the plant and ``u_cmd`` with no
source.)

* :func:`check_interconnection`: refuses what is not an interconnection whose maps fit its blocks;
* :func:`block_names`: the loop's block names, unique, in ``syslist`` order;
* :func:`connections` (and :func:`connections_text`): one :class:`Connection` per nonzero entry of
  ``connect_map``, plus the loop's external inputs and outputs.

The pictures of :mod:`mrcontrol.drawing` and the edits of :mod:`mrcontrol.compose` are built on these
records.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple

import control
import numpy as np

from .errors import ParameterError

__all__ = ["Connection", "Connections", "block_names", "check_interconnection", "connections",
           "connections_text"]


class Connection(NamedTuple):
    """One signal path of a loop: ``destination.destination_signal`` receives ``gain * source.source_signal``.

    ``kind`` is ``"connection"`` (a nonzero entry of ``connect_map``: a block output feeds a block
    input), ``"input"`` (an entry of ``input_map``: ``source`` is None and ``source_signal`` is the
    loop's input label) or ``"output"`` (an entry of ``output_map``: ``destination`` is None and
    ``destination_signal`` is the loop's output label; the source signal is a block output, or a block
    input when the loop exposes one).
    """

    source: object              #: block name (str), or None for an input of the loop
    source_signal: str
    destination: object         #: block name (str), or None for an output of the loop
    destination_signal: str
    gain: float = 1.0
    kind: str = "connection"

    def __str__(self) -> str:
        gain = "" if self.gain == 1 else f"  (gain {self.gain:g})"
        return f"{_end(self.source, self.source_signal, 'input')} -> " \
               f"{_end(self.destination, self.destination_signal, 'output')}{gain}"


def _end(block, signal, outside):
    return f"{outside} {signal}" if block is None else f"{block}.{signal}"


class Connections(list):
    """The :class:`Connection` records of one loop, a list whose ``str`` is :func:`connections_text`."""

    def __init__(self, records: Iterable[Connection] = (), name: str = "", blocks: Iterable[str] = ()) -> None:
        """Make the list.

        Parameters
        ----------
        records : iterable of Connection
        name : str
            The loop's name.
        blocks : sequence of str
            Its block names, in ``syslist`` order.
        """
        super().__init__(records)
        self.name, self.blocks = name, tuple(blocks)

    def __str__(self) -> str:
        lines = [f"{self.name or 'loop'}: {len(self.blocks)} blocks ({', '.join(self.blocks)})"]
        for kind, title in (("input", "inputs of the loop"), ("connection", "connections (connect_map)"),
                            ("output", "outputs of the loop")):
            group = [c for c in self if c.kind == kind]
            lines.append(f"{title}: {len(group) or 'none'}")
            left = [_end(c.source, c.source_signal, "input") for c in group]
            width = max(map(len, left), default=0)
            for c, text in zip(group, left):
                gain = "" if c.gain == 1 else f"  (gain {c.gain:g})"
                lines.append(f"  {text.ljust(width)} -> {_end(c.destination, c.destination_signal, 'output')}{gain}")
        return "\n".join(lines)


def check_interconnection(loop: object) -> None:
    """Refuse anything but a ``control.InterconnectedSystem`` whose maps fit the signals of its blocks.

    Parameters
    ----------
    loop : object
        What should be a loop, from :func:`~mrcontrol.closed_loop.build_loop` or :func:`control.interconnect`.

    Raises
    ------
    ParameterError
        ``loop`` is not a ``control.InterconnectedSystem`` (a :class:`~mrcontrol.scenario.Scenario`,
        say), or the shape of its ``connect_map``, ``input_map`` or ``output_map`` does not match the
        inputs and outputs of ``loop.syslist``.

    Examples
    --------
    >>> import mrcontrol as mr
    >>> check_interconnection(mr.build_loop()) is None
    True
    >>> check_interconnection(mr.Scenario())         # doctest: +NORMALIZE_WHITESPACE
    Traceback (most recent call last):
    ...
    mrcontrol.errors.ParameterError: loop = Scenario: expected a control.InterconnectedSystem;
    pass mrcontrol.build_loop(scenario) instead of the scenario
    """
    if not isinstance(loop, control.InterconnectedSystem):
        kind = type(loop).__name__
        fix = ("pass mrcontrol.build_loop(scenario) instead of the scenario" if kind == "Scenario" else
               "build one with mrcontrol.build_loop(scenario) or control.interconnect([...])")
        raise ParameterError(f"loop = {kind}: expected a control.InterconnectedSystem; {fix}")
    n_in = sum(s.ninputs for s in loop.syslist)
    n_out = sum(s.noutputs for s in loop.syslist)
    shapes = {"connect_map": (loop.connect_map.shape, (n_in, n_out)),
              "input_map": (loop.input_map.shape[:1], (n_in,)),
              "output_map": (loop.output_map.shape[1:], (n_out + n_in,))}
    for what, (got, want) in shapes.items():
        if tuple(got) != want:
            raise ParameterError(f"loop.{what}: shape {getattr(loop, what).shape} does not match the "
                                 f"signals of loop.syslist ({n_in} inputs, {n_out} outputs); rebuild the loop "
                                 "with control.interconnect")


def block_names(loop: control.InterconnectedSystem) -> list[str]:
    """The loop's block names, unique, in ``syslist`` order: the names :class:`Connection` records use.

    A repeated name gets ``_1``, ``_2``, … on its later blocks, as python-control does; a block without
    a name is ``sys``.

    Parameters
    ----------
    loop : control.InterconnectedSystem

    Returns
    -------
    list of str
        One name per block of ``loop.syslist``.

    Examples
    --------
    >>> import mrcontrol as mr
    >>> block_names(mr.build_loop())
    ['traj', 'flow', 'dist', 'noise', 'sensor', 'ctrl', 'sat', 'plant', 'err']
    """
    names: list[str] = []
    seen: dict[str, int] = {}
    for sys in loop.syslist:
        name = sys.name or "sys"
        names.append(name if name not in seen else f"{name}_{seen[name]}")
        seen[name] = seen.get(name, 0) + 1
    return names


def connections(loop: control.InterconnectedSystem) -> Connections:
    """The connections of a loop as its maps hold them: who feeds each block input, with what gain.

    One record per nonzero entry of ``loop.connect_map`` (kind ``"connection"``, ordered by the input
    they feed), after the loop's inputs (``input_map``) and before its outputs (``output_map``).

    Parameters
    ----------
    loop : control.InterconnectedSystem
        From :func:`~mrcontrol.closed_loop.build_loop` or :func:`control.interconnect`.

    Returns
    -------
    Connections
        A list of :class:`Connection`; ``str()`` of it is the table of :func:`connections_text`.

    Examples
    --------
    >>> import mrcontrol as mr
    >>> [str(c) for c in connections(mr.build_loop()) if c.destination == "plant"]
    ['sat.u_sat[0] -> plant.u[0]', 'flow.v_f[0] -> plant.v_f[0]', 'dist.d[0] -> plant.d[0]']
    """
    check_interconnection(loop)
    names = block_names(loop)
    ins = [(names[b], lbl) for b, s in enumerate(loop.syslist) for lbl in s.input_labels]
    outs = [(names[b], lbl) for b, s in enumerate(loop.syslist) for lbl in s.output_labels]
    records = [Connection(None, loop.input_labels[j], *ins[int(i)], float(loop.input_map[i, j]), "input")
               for j, i in zip(*np.nonzero(loop.input_map.T))]
    records += [Connection(*outs[int(k)], *ins[int(i)], float(loop.connect_map[i, k]))
                for i, k in zip(*np.nonzero(loop.connect_map))]
    stacked = outs + ins
    records += [Connection(*stacked[int(k)], None, loop.output_labels[o], float(loop.output_map[o, k]), "output")
                for o, k in zip(*np.nonzero(loop.output_map))]
    return Connections(records, loop.name, names)


def connections_text(loop: control.InterconnectedSystem) -> str:
    """The connection table of a loop as text: inputs, connections (``source -> destination``), outputs.

    Parameters
    ----------
    loop : control.InterconnectedSystem

    Examples
    --------
    >>> import mrcontrol as mr
    >>> print(connections_text(mr.build_loop()))        # doctest: +ELLIPSIS
    loop: 9 blocks (traj, flow, dist, noise, sensor, ctrl, sat, plant, err)
    inputs of the loop: none
    connections (connect_map): 14
      plant.p[0]   -> sensor.p[0]
    ...
      ctrl.u[0]    -> ctrl.u_cmd[0]
      ctrl.u[0]    -> sat.u[0]
      sat.u_sat[0] -> plant.u[0]
    ...
    """
    return str(connections(loop))
