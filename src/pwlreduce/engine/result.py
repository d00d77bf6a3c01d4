"""Result objects of the simulators: :class:`Event`, :class:`Trajectory`, :class:`FlowResult`."""

from __future__ import annotations

import operator
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple, overload

import numpy as np

from .._util import DIMENSION_ATTRS

__all__ = ["Event", "EventLog", "Trajectory", "FlowResult", "EVENT_KINDS", "STATUS_MESSAGES"]

#: kinds of events: a transversal crossing, a touch of a surface without crossing, and the
#: arrival on a jump surface where the field on the far side points back (Filippov sliding), the
#: end of a sliding motion, and a departure from a repulsive sliding set (Filippov layer:
#: :mod:`pwlreduce.engine.filippov`)
EVENT_KINDS = ("crossing", "grazing", "sliding-start", "sliding-end", "repulsive")

#: ``Trajectory.status`` codes
STATUS_MESSAGES = {
    0: "the end of the time span was reached",
    1: "stopped at a sliding onset on a jump surface",
}


class Event(NamedTuple):
    """One switching event (an immutable named tuple).

    Attributes
    ----------
    t : float
        Time of the event (located to about 1e-13 relative to max(|t|, the fastest time scale)).
    z : ndarray, shape (n,)
        Model state at ``t``; its switching function ``surface`` vanishes there to round-off.
    surface : int
        Index of the switching function.
    surface_name : str
    kind : str
        ``"crossing"``, ``"grazing"`` (the trajectory touches the surface within round-off and
        stays on its side) or ``"sliding-start"`` (see :data:`EVENT_KINDS`).
    region_before, region_after : int
        Active region just before and just after ``t``; ``region_after`` is −1 at a sliding
        onset (the motion continues on the surface).
    """

    t: float
    z: np.ndarray
    surface: int
    surface_name: str
    kind: str
    region_before: int
    region_after: int

    def __eq__(self, other):
        if not isinstance(other, Event):
            return NotImplemented
        return (self.t, self.surface, self.kind, self.region_before, self.region_after) == (
            other.t,
            other.surface,
            other.kind,
            other.region_before,
            other.region_after,
        ) and np.array_equal(self.z, other.z)

    def __ne__(self, other):
        eq = self.__eq__(other)
        return eq if eq is NotImplemented else not eq

    def __repr__(self) -> str:
        return (
            f"Event(t={self.t:.15g}, surface={self.surface_name!r}, kind={self.kind!r}, "
            f"region {self.region_before} -> {self.region_after})"
        )


# unhashable, like the array z it holds: set after the class, since a
# type checker reads every name in a NamedTuple body as a field
Event.__hash__ = None  # type: ignore[assignment]


#: ``long_name`` (short: xarray builds axis labels from it), a ``description`` with the details and
#: (for times) ``units`` of the variables of :meth:`Trajectory.to_xarray`
_TRAJECTORY_ATTRS = {
    "t": {"long_name": "time", "units": "s"},
    **DIMENSION_ATTRS,
    "z": {"long_name": "model state"},
    "y_full": {"long_name": "full state", "description": "in the user's coordinates"},
    "region": {"long_name": "active region", "description": "-1: sliding"},
    "event_t": {"long_name": "event time", "units": "s"},
    "event_surface": {"long_name": "event surface", "description": "switching surface of the event"},
    "event_element": {
        "long_name": "event element",
        "description": "system element whose switching surface it is (empty: internal to a reduced model)",
    },
    "event_kind": {"long_name": "event kind"},
    "event_region_before": {"long_name": "region before the event"},
    "event_region_after": {"long_name": "region after the event", "description": "-1: sliding"},
    "event_z": {"long_name": "model state at the event"},
    "sliding_start": {"long_name": "sliding start", "units": "s", "description": "start of a sliding motion"},
    "sliding_end": {"long_name": "sliding end", "units": "s", "description": "end of a sliding motion"},
    "sliding_surface": {"long_name": "sliding surface", "description": "surface of a sliding motion"},
}


class EventLog(Sequence[Event]):
    """The events of a run as the kernel logged them, in compact arrays: a read-only sequence of
    :class:`Event` that makes each event when it is read (indexing, iteration), so that a long run
    keeps about 8 (n + 5) bytes an event instead of the Event objects (some 400 bytes each).

    It equals the tuple of the same events; ``tuple(log)`` makes them all.

    Parameters
    ----------
    t : ndarray, shape (N,)
    z : ndarray, shape (N, n)
    surface, kind, region_before, region_after : ndarray of int, shape (N,)
        ``kind`` indexes :data:`EVENT_KINDS`.
    surface_names : sequence of str
    """

    __slots__ = ("_t", "_z", "_surface", "_kind", "_before", "_after", "_names")

    def __init__(self, t, z, surface, kind, region_before, region_after, surface_names):
        self._t = np.array(t, dtype=float)
        self._z = np.array(z, dtype=float)
        self._surface, self._kind = np.array(surface, dtype=np.int64), np.array(kind, dtype=np.int64)
        self._before, self._after = np.array(region_before, dtype=np.int64), np.array(region_after, dtype=np.int64)
        for a in (self._t, self._z, self._surface, self._kind, self._before, self._after):
            a.setflags(write=False)
        self._names = tuple(surface_names)

    @classmethod
    def of(cls, run) -> EventLog:
        """The events of an exact run (:class:`.exact.ExactRun`: its ``raw_events``, the kernel's
        buffers, and its model's surface names)."""
        t, z, surface, kind, _, before, after = run.raw_events
        return cls(t, z, surface, kind, before, after, run.rt.surface_names)

    def __len__(self) -> int:
        return int(self._t.size)

    @overload
    def __getitem__(self, i: int) -> Event: ...

    @overload
    def __getitem__(self, i: slice) -> tuple[Event, ...]: ...

    def __getitem__(self, i):
        if isinstance(i, slice):
            return tuple(self[j] for j in range(*i.indices(len(self))))
        i = operator.index(i)
        n = len(self)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(f"EventLog index {i} out of range for {n} events")
        s = int(self._surface[i])
        return Event(
            float(self._t[i]), self._z[i], s, self._names[s], EVENT_KINDS[int(self._kind[i])],
            int(self._before[i]), int(self._after[i]),
        )  # fmt: skip

    def __iter__(self) -> Iterator[Event]:
        for i in range(len(self)):
            yield self[i]

    def __eq__(self, other) -> bool:
        if not isinstance(other, (EventLog, tuple, list)):
            return NotImplemented
        return len(self) == len(other) and all(a == b for a, b in zip(self, other))

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"EventLog({len(self)} events)"


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A simulated trajectory, sampled on a time grid (scipy-like).

    Attributes
    ----------
    t : ndarray, shape (n_t,)
        Sample times (the requested ``t_eval`` up to ``t_end``).
    z : ndarray, shape (n_t, n)
        Model states at ``t``, one row per sample (time first, as in a table or a DataFrame).
    y : ndarray, shape (n, n_t)
        The same states one row per state, as scipy's ``solve_ivp(...).y`` (a read-only view
        ``z.T``, no copy).
    y_full : ndarray, shape (n_t, n_out)
        Full state in the user's coordinates, ``L_r z + K_r φ(t)`` with r the region the
        simulation was in at ``t`` (:meth:`pwlreduce.runtime.PWAModel.lift`); for a reduced model
        these are the reconstructed fast variables.
    state_names, output_names : tuple of str
    events : sequence of Event
        A tuple, or for a run of the exact engine an :class:`EventLog` (the same events, kept in
        compact arrays).
    region : ndarray of int, shape (n_t,)
        Active region at each sample.
    z_end : ndarray, shape (n,)
        State at ``t_end``.
    t_end : float
        End of the run: ``t_span[1]``, or the time of a sliding onset (status 1).
    status : int
        0: the end of the span was reached; 1: stopped at a sliding onset on a jump surface.
    message : str
    method : str
        ``"exact"`` or ``"scipy:<method>"``.
    sliding_intervals : tuple of (float, float, int)
        Filippov sliding motions (t_start, t_end, surface index); empty for continuous models
        (and for ``simulate(..., sliding="stop")``).  Samples inside them have ``region == -1``.
    surface_names, surface_elements : tuple
        Of the model's surfaces (``PWAModel.surface_names`` and ``surface_elements``: the system
        element whose switching each surface is, None for one internal to a reduced model);
        :meth:`element_of` gives an event's.
    """

    t: np.ndarray
    z: np.ndarray
    y_full: np.ndarray
    state_names: tuple[str, ...]
    output_names: tuple[str, ...]
    events: Sequence[Event]
    region: np.ndarray
    z_end: np.ndarray
    t_end: float
    status: int
    message: str
    method: str = "exact"
    surface_names: tuple[str, ...] = field(default=(), repr=False)
    surface_elements: tuple[str | None, ...] = field(default=(), repr=False)
    sliding_intervals: tuple[tuple[float, float, int], ...] = ()

    @classmethod
    def from_run(cls, rt, run, samples, method: str, sliding_intervals=()) -> Trajectory:
        """Assemble the trajectory of a finished run.

        Parameters
        ----------
        rt : PWAModel
        run : object
            Any run record with ``events``, ``z_end``, ``t_end``, ``status``, ``message``.
        samples : tuple (t (n_t,), z (n_t, n), region (n_t,), y_full (n_t, n_out))
        method : str
        sliding_intervals : sequence of (t_start, t_end, surface)
        """
        ts, zs, rs, ys = samples
        for a in (ts, zs, rs, ys):
            a.setflags(write=False)
        return cls(
            t=ts,
            z=zs,
            y_full=ys,
            state_names=tuple(rt.state_names),
            output_names=tuple(rt.output_names),
            events=EventLog.of(run) if hasattr(run, "raw_events") else tuple(run.events),
            region=rs,
            z_end=np.array(run.z_end),
            t_end=float(run.t_end),
            status=int(run.status),
            message=run.message,
            method=method,
            surface_names=tuple(rt.surface_names),
            surface_elements=tuple(rt.surface_elements),
            sliding_intervals=tuple((float(a), float(b), int(j)) for a, b, j in sliding_intervals),
        )

    def sliding_time(self, t_from: float = -np.inf, t_to: float = np.inf) -> float:
        """Total time spent sliding inside [t_from, t_to]."""
        return float(sum(max(0.0, min(b, t_to) - max(a, t_from)) for a, b, _ in self.sliding_intervals))

    @property
    def y(self) -> np.ndarray:
        """The model states as scipy's ``sol.y``: shape (n, n_t), a view of ``z.T``."""
        return self.z.T

    @property
    def n_events(self) -> int:
        return len(self.events)

    @property
    def success(self) -> bool:
        """True when the end of the time span was reached."""
        return self.status == 0

    def element_of(self, event: Event) -> str | None:
        """The system element whose switching surface the event is on (``PWAModel.surface_elements``),
        None for a surface internal to a reduced model (a piece difference) or an unknown one."""
        j = int(event.surface)
        return self.surface_elements[j] if 0 <= j < len(self.surface_elements) else None

    def events_table(self) -> list[tuple[float, str, str]]:
        """Rows ``(t, surface_name, kind)``, one per event."""
        return [(e.t, e.surface_name, e.kind) for e in self.events]

    def crossings(self, surface: int | str | None = None) -> np.ndarray:
        """Times of the crossings (of one surface, by index or name, or of all)."""
        if isinstance(surface, str):
            surface = self.surface_names.index(surface)
        return np.array(
            [e.t for e in self.events if e.kind == "crossing" and (surface is None or e.surface == surface)]
        )

    def to_dataframe(self):
        """The time history as a ``pandas.DataFrame``: one row per sample, indexed by ``t``, with a
        column per model state (``z:NAME``), per lifted output (the user's states, by name) and the
        active ``region``.

        ``to_xarray().to_dataframe()`` is the product of all the dataset's dimensions (samples,
        events, sliding intervals: no rows when there is no sliding interval), so the time history
        has this method of its own; the events are :attr:`events` (or ``to_xarray()``'s
        ``event`` variables).
        """
        import pandas as pd

        cols = {f"z:{n}": self.z[:, i] for i, n in enumerate(self.state_names)}
        cols.update({n: self.y_full[:, i] for i, n in enumerate(self.output_names)})
        cols["region"] = np.asarray(self.region)
        return pd.DataFrame(cols, index=pd.Index(np.asarray(self.t), name="t"))

    def to_xarray(self):
        """The trajectory as an ``xarray.Dataset`` (xarray is imported here, lazily).

        Variables ``z`` (t, state), ``y_full`` (t, output), ``region`` (t) and the events along
        a dimension ``event`` (``event_t``, ``event_surface``, ``event_kind``,
        ``event_region_before``, ``event_region_after``, ``event_z``), and the sliding intervals
        along ``sliding`` (``sliding_start``, ``sliding_end``, ``sliding_surface``).  Every
        variable and coordinate has a ``long_name``, times ``units`` (``"s"``: the model's time
        unit); the states are in the user's units, which a system does not declare (the convention
        of :mod:`pwlreduce.files.frc_file`).  Its ``to_dataframe()`` crosses every dimension; the
        time history as a table is :meth:`to_dataframe`.
        """
        try:
            import xarray as xr
        except ImportError:  # pragma: no cover - xarray is a dependency of the package
            raise ImportError("Trajectory.to_xarray needs xarray: pip install xarray") from None

        ev = self.events
        ds = xr.Dataset(
            {
                "z": (("t", "state"), self.z),
                "y_full": (("t", "output"), self.y_full),
                "region": (("t",), self.region),
                "event_t": (("event",), np.array([e.t for e in ev], dtype=float)),
                "event_surface": (("event",), np.array([e.surface_name for e in ev], dtype=object)),
                "event_element": (("event",), np.array([self.element_of(e) or "" for e in ev], dtype=object)),
                "event_kind": (("event",), np.array([e.kind for e in ev], dtype=object)),
                "event_region_before": (("event",), np.array([e.region_before for e in ev], dtype=int)),
                "event_region_after": (("event",), np.array([e.region_after for e in ev], dtype=int)),
                "event_z": (
                    ("event", "state"),
                    np.array([e.z for e in ev], dtype=float).reshape(len(ev), len(self.state_names)),
                ),
                "sliding_start": (("sliding",), np.array([a for a, _, _ in self.sliding_intervals], dtype=float)),
                "sliding_end": (("sliding",), np.array([b for _, b, _ in self.sliding_intervals], dtype=float)),
                "sliding_surface": (("sliding",), np.array([j for _, _, j in self.sliding_intervals], dtype=int)),
            },
            coords={"t": self.t, "state": list(self.state_names), "output": list(self.output_names)},
            attrs={"status": self.status, "message": self.message, "t_end": self.t_end, "method": self.method},
        )
        for name, attrs in _TRAJECTORY_ATTRS.items():
            ds[name].attrs.update(attrs)
        return ds


@dataclass(frozen=True, eq=False)
class FlowResult:
    """Result of :func:`pwlreduce.engine.flow`.

    Attributes
    ----------
    z1 : ndarray, shape (n,)
        State at ``t_end`` (= t1 unless the run stopped at a sliding onset).
    Phi : ndarray, shape (n, n) or None
        ∂z1/∂z0: the product of the region propagators e^{M_r Δt} and the saltation matrices
        of the crossings (``jacobian=True`` only).
    events : tuple of Event
    t_end : float
    status : int
        As :attr:`Trajectory.status`.
    message : str
    sliding_intervals : tuple of (float, float, int)
        Filippov sliding motions (:func:`pwlreduce.engine.filippov_flow` only).
    """

    z1: np.ndarray
    Phi: np.ndarray | None
    events: tuple[Event, ...]
    t_end: float = np.nan
    status: int = 0
    message: str = STATUS_MESSAGES[0]
    sliding_intervals: tuple[tuple[float, float, int], ...] = ()
