"""The thread-safe channel between the GUI (viser's threads, one per event) and the simulation thread.

GUI callbacks never touch the simulation: they call :meth:`ControlChannel.set`
or :meth:`ControlChannel.command`, which validate the value and queue an
event under a lock. The simulation thread drains the queue between two solver
steps (:meth:`ControlChannel.drain`), so a step always sees one consistent
control. The channel also holds the current value of every control, the one
all browser tabs show.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass
from typing import Any


class ControlError(ValueError):
    """A control value that cannot be applied (not a number, not finite, not one of the choices)."""


@dataclass(frozen=True)
class Setting:
    """One control: its label in the GUI, its kind and allowed values, and how it is applied.

    ``applies``: "live" (the next step sees it), "rebuild" (a new model, the cloth
    keeps its shape), "restart" (a new model from the scene's start shape) or
    "display" (the simulation does not see it).
    """

    label: str
    kind: str  # "float", "int", "choice", "bool"
    applies: str
    lo: float = -math.inf
    hi: float = math.inf
    choices: tuple = ()

    def check(self, name: str, value: Any) -> Any:
        """The value as it will be applied: floats clamped into [lo, hi]; anything else refused."""
        if self.kind in ("float", "int"):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                try:
                    value = float(value)  # a number sent as text by a client
                except (TypeError, ValueError):
                    raise ControlError(f"{self.label} = {value!r} is not allowed: expected a number in "
                                       f"[{self.lo:g}, {self.hi:g}]") from None
            if not math.isfinite(value):
                raise ControlError(f"{self.label} = {value!r} is not allowed: expected a finite number in "
                                   f"[{self.lo:g}, {self.hi:g}]")
            value = min(max(float(value), self.lo), self.hi)
            return int(round(value)) if self.kind == "int" else value
        if self.kind == "choice":
            if value not in self.choices:
                raise ControlError(f"{self.label} = {value!r} is not allowed: expected one of "
                                   + ", ".join(repr(c) for c in self.choices))
            return value
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise ControlError(f"{self.label} = {value!r} is not allowed: expected true or false")
            return value
        raise AssertionError(self.kind)


@dataclass(frozen=True)
class Event:
    """One queued change: ``("set", name, value)`` or ``("command", name, payload)``."""

    kind: str
    name: str
    value: Any = None
    serial: int = 0


class ControlChannel:
    """Current control values plus a FIFO of events, shared by any number of threads."""

    def __init__(self, settings: dict[str, Setting], values: dict[str, Any]):
        missing = set(settings) - set(values)
        if missing:
            raise ValueError(f"no initial value for {sorted(missing)}")
        self.settings = dict(settings)
        self._lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._values = {k: settings[k].check(k, v) for k, v in values.items() if k in settings}
        self._queue: deque[Event] = deque()
        self._serial = 0
        self.version = 0  # bumped whenever a value changes (the GUI re-reads them)

    # --- any thread (GUI callbacks, tests) ---

    def set(self, name: str, value: Any) -> Any:
        """Validate ``value`` (clamp or refuse), store it and queue it; return the value stored.

        Raises :class:`ControlError` for a refused value (nothing is queued then)
        and KeyError for an unknown control. Setting the current value queues nothing.
        """
        v = self.settings[name].check(name, value)
        with self._lock:
            if self._values.get(name) == v:
                return v
            self._values[name] = v
            self.version += 1
            self._serial += 1
            self._queue.append(Event("set", name, v, self._serial))
            self._wake.notify_all()
        return v

    def command(self, name: str, payload: Any = None) -> None:
        """Queue a command (play, pause, step, reset, place_pinch, ...)."""
        with self._lock:
            self._serial += 1
            self._queue.append(Event("command", name, payload, self._serial))
            self._wake.notify_all()

    def get(self, name: str) -> Any:
        with self._lock:
            return self._values[name]

    def values(self) -> dict[str, Any]:
        with self._lock:
            return dict(self._values)

    # --- the simulation thread ---

    def drain(self) -> list[Event]:
        """Every queued event, oldest first; the queue is empty afterwards."""
        with self._lock:
            out = list(self._queue)
            self._queue.clear()
        return out

    def wait(self, timeout_s: float) -> None:
        """Sleep until an event is queued or ``timeout_s`` passes."""
        with self._lock:
            if not self._queue:
                self._wake.wait(timeout_s)

    def sync(self, values: dict[str, Any]) -> None:
        """Store values that the simulation decided (a new scene's wetness, a refused change undone).

        Queues no event: the simulation already holds them.
        """
        with self._lock:
            changed = False
            for k, v in values.items():
                v = self.settings[k].check(k, v)
                if self._values.get(k) != v:
                    self._values[k] = v
                    changed = True
            if changed:
                self.version += 1
