"""A plant behind an OPC UA server, as a :class:`rkctl.sim.PlantIO`: paced, watched, reconnecting.

:class:`OpcUaPlant` keeps the synchronous ``read()`` / ``write(u)`` face the
closed loop expects (:func:`rkctl.runner.run_closed_loop` runs it unchanged);
the asynchronous OPC UA work runs in a helper thread
(:mod:`rkctl.rig.io_thread`), one request per phase of a sample, each waited on
with the sample's deadline: one Read of every value, one Write of the command
and (lockstep) the Step call.

Pacing. *Lockstep* (the plant-server's ``rig.Step``): read, compute, write
the command and call Step; the server advances one sample per call. *Real
time*: sample n is released at t0 + n·P (:mod:`rkctl.rig.pacing`) and must
have read, computed and written within ``budget``·P of its release.

Watchdog. A sample that misses its deadline (released too late, read, compute
or write late), or whose connection is lost, is counted and logged
(:mod:`rkctl.rig.timing`); its command is the plant's declared fallback
(:attr:`rkctl.model.Manifest.safety`): the safe input or the last command that
reached the plant in time (``fallback`` for a missed deadline,
``lost_connection`` for a lost connection). ``write`` returns it, so the run
records it and the loop predicts with it.

Data quality. Each measurement is read with its status code and source
timestamp (:func:`rkctl.rig.quality.classify`); a bad one is a dropout, NaN.

Reconnect. A lost connection is re-opened in the helper thread
(:mod:`rkctl.rig.link`) while the loop goes on: in real time the samples of
the gap are recorded as lost; in lockstep the next read waits for the server.
"""

from __future__ import annotations

import math
import time
from typing import Any, Sequence

import numpy as np

from rkctl.model.manifest import Manifest
from rkctl.rig.io_thread import Deadline
from rkctl.rig.link import Link
from rkctl.rig.mapping import NodeMap, default_mapping
from rkctl.rig.options import RigError, RigOptions, Security
from rkctl.rig.pacing import Pacer
from rkctl.rig.protocol import parse_endpoint, quiet_asyncua, utc_seconds
from rkctl.rig.quality import decode
from rkctl.rig.restarts import RestartWatch
from rkctl.rig.session import Fatal, Session
from rkctl.rig.timing import RigStats, TimingLog
from rkctl.sim.plant_io import PlantStopped, Reading

__all__ = ["OpcUaPlant"]


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


class OpcUaPlant:
    """A plant behind an OPC UA server, as a :class:`rkctl.sim.PlantIO` (see the module docstring).

    Parameters
    ----------
    endpoint : str
        ``opc.tcp://HOST:PORT``.
    manifest : Manifest
        The generated model the server's plant follows.
    u_init : sequence (nu,)
        The command held before the first sample [input units] (the "last good command" of ``hold`` until one is written).
    mapping : NodeMap, optional
        Node ids (default: the plant-server layout, :func:`rkctl.rig.mapping.default_mapping`).
    security : Security
        Credentials and encryption.
    options : RigOptions
        Pacing, deadlines and patience.
    log : callable, optional
        ``log(line)`` for events (misses, lost and regained connections), at most a few lines per second.

    Attributes
    ----------
    Ts : float
        Sample time of the plant [s].
    period : float
        Wall-clock period of a sample, Ts/speed [s] (real time); 0 in lockstep.
    lockstep : bool
        Paced by the server's Step method.
    stats : RigStats
        Counts of the run (dropouts, gaps, reconnects, events).
    """

    def __init__(self, endpoint: str, manifest: Manifest, u_init: Sequence[float], *, mapping: NodeMap | None = None,
                 security: Security = Security(), options: RigOptions = RigOptions(), log: Any = None):
        parse_endpoint(endpoint, "OpcUaPlant.endpoint")
        security.check()
        options.check()
        safety = manifest.safety
        if safety is None:
            raise ValueError(f"model '{manifest.model}' declares no safe behaviour: add Plant(safety={{'fallback': 'safe' or 'hold', "
                             "'u_safe': [...]}) to its plant file and regenerate (a real rig needs its safe input)")
        quiet_asyncua()
        self.endpoint, self.manifest, self.safety, self.options, self.security = endpoint, manifest, safety, options, security
        self.mapping = mapping if mapping is not None else default_mapping(manifest)
        self.Ts = manifest.Ts
        self.inputs = manifest.signals("inputs")
        self.nm, self.nu = len(manifest.signals("measurements")), len(self.inputs)
        self._log = log or (lambda line: None)
        self._last_good = [float(v) for v in u_init]
        self._last_sent: list[float] | None = None
        self._n = 0
        self.stats = RigStats()
        self.timing = TimingLog()
        self.stopped_reason: str | None = None
        self.safe_written = False
        self.first_server_sample: int | None = None  # the server's sample counter at this run's first reading
        self._closed = False
        self._last_log = 0.0
        self._cur: dict[str, Any] = {}
        meas = manifest.signals("measurements")
        self.watch = RestartWatch(options.restart_after, options.restart_wait, [s.lo for s in meas], [s.hi for s in meas],
                                  [r is not None for r in self.mapping.nodes("measurements")] or [False] * self.nm)
        self._session = Session(endpoint, manifest, self.mapping, security, options.io_timeout)
        self.link = Link(endpoint, self._session, options)
        try:
            self.link.first_connect()
            self.watch.connected(0, self._session.server_start)
            self._seen_generation = self.link.generation
            self._configure()
        except BaseException:
            self.link.close()
            raise

    def _configure(self) -> None:
        """Pacing from the options and what the server says of itself; the plant-server reset if asked."""
        options, info, endpoint = self.options, self._session.info, self.endpoint
        self.lockstep = options.lockstep if options.lockstep is not None else info.get("mode") == "lockstep"
        if self.lockstep and self._session.step_ids is None:
            raise RigError(f"{endpoint}: lockstep needs the server's step method (rig.Step, or \"step\" in the mapping file)")
        if info.get("mode") == "realtime" and options.lockstep:
            raise RigError(f"{endpoint}: the server runs in real time; it has no lockstep step (drop RigOptions.lockstep)")
        served = info.get("speed") if isinstance(info.get("speed"), float) else None
        if options.speed is not None and served is not None and not self.lockstep and abs(served - options.speed) > 1e-9:
            raise RigError(f"RigOptions.speed {options.speed:g}: the server runs at speed {served:g}")
        self.speed = float(options.speed if options.speed is not None else (served if served is not None else 1.0))
        self.period = 0.0 if self.lockstep else self.Ts / self.speed
        self.pacer = Pacer(self.period, options.phase, options.budget)
        m = self.mapping.max_age
        self.max_age = None if self.lockstep or m is None else (1.5 * self.period if math.isnan(m) else m)
        if options.reset:
            try:
                self.link.call(self._session.reset(), options.io_timeout)
            except Fatal as exc:
                raise RigError(str(exc)) from None
            except (Deadline, Exception) as exc:
                raise RigError(f"{endpoint}: rig.Reset failed ({type(exc).__name__})") from None

    # -- connection events -------------------------------------------------------------
    def _lose(self, why: str) -> None:
        """The connection broke: log it once, reconnect in the helper thread."""
        self.watch.gap(self._n)
        if self.link.lose():
            self._event(f"sample {self._n}: connection lost ({why}); reconnecting")

    def _event(self, line: str) -> None:
        self.stats.events.append(line)
        now = time.monotonic()
        if now - self._last_log > 0.2 or "connection" in line:
            self._last_log = now
            self._log(line)

    def _check_alive(self) -> None:
        """Raise :class:`PlantStopped` when the connection cannot come back."""
        link = self.link
        if link.fatal is not None:
            self.stopped_reason = link.fatal
            raise PlantStopped(link.fatal)
        if link.gone_for() > self.options.give_up:
            first = self.stats.gaps[-1].first if self.stats.gaps else self._n
            self.stopped_reason = (f"the connection to {self.endpoint} has been lost since sample {first}; "
                                   f"no reconnect within {self.options.give_up:g} s")
            raise PlantStopped(self.stopped_reason)

    # -- PlantIO ---------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Time of the current sample, n·Ts [s] (plant time)."""
        return self._n * self.Ts

    def _release(self) -> tuple[float, float, float]:
        """(release, start, deadline) of sample n [s, monotonic]: waits for its release in real time."""
        if self.lockstep:
            self.link.wait_up(self._check_alive)  # the server paces the run: wait for it to come back
            start = time.monotonic()
            if self.pacer.t0 is None:
                self.pacer.t0 = start
            return start, start, math.inf
        release, deadline = self.pacer.release(self._n, time.monotonic())
        delay = release - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        return release, time.monotonic(), deadline

    def read(self) -> Reading:
        """The measurements of sample n: paced, checked (status, timestamp), NaN where missing."""
        if self._closed:
            raise PlantStopped("the connection was closed")
        self._check_alive()
        release, start, deadline = self._release()
        if self.link.connected and self.link.generation != self._seen_generation:  # a new connection: the same server?
            self._seen_generation = self.link.generation
            self.watch.connected(self._n, self._session.server_start)
        cur = self._cur = {"n": self._n, "release_s": release - (self.pacer.t0 or 0.0), "start_late_ms": 1e3 * (start - release), "read_ms": math.nan,
                           "compute_ms": math.nan, "write_ms": math.nan, "cycle_ms": math.nan, "latency_ms": math.nan, "miss": "", "link": int(self.link.connected),
                           "fallback": 0, "dropouts": self.nm, "age_ms": math.nan, "server_sample": -1, "restart": "", "_start": start, "_deadline": deadline, "_step": None}
        self.timing.start(cur)
        if not self.link.connected:
            return self._miss("link")
        if start > deadline:
            return self._miss("late")
        o = self.options
        try:
            dvs = self.link.call(self._session.read(), min(deadline - start, o.io_timeout))
        except Deadline:
            if time.monotonic() - self.link.last_ok >= o.io_timeout:  # a server that no longer answers at all
                self._lose(f"no answer for {o.io_timeout:g} s")
                return self._miss("link")
            return self._miss("read")
        except KeyboardInterrupt:
            raise
        except BaseException as exc:
            self._lose(_one_line(exc))
            return self._miss("link")
        done = self.link.last_ok = time.monotonic()
        cur["read_ms"] = 1e3 * (done - start)
        cur["_read_done"] = done
        return self._reading(dvs, cur)

    def _reading(self, dvs: list[Any], cur: dict[str, Any]) -> Reading:
        s = self._session
        groups, ages = decode(dvs, s.slices, s.read_refs, self.mapping, time.time(), self.max_age, self.stats.dropouts)
        m = groups["measurements"] or [math.nan] * self.nm
        cur["dropouts"] = sum(1 for v in m if not math.isfinite(v))
        cur["age_ms"] = 1e3 * max(ages) if ages else math.nan
        if s.sample_index is not None:
            dv = dvs[s.sample_index]
            k = dv.Value.Value if dv.StatusCode.is_good() and dv.Value is not None else None
            if isinstance(k, int) and not isinstance(k, bool) and not self.lockstep:  # the server's step re-anchors the grid
                cur["_step"] = self.pacer.observe(self._n, k, utc_seconds(dv.SourceTimestamp))
            if isinstance(k, int) and not isinstance(k, bool):
                prev = self.timing.previous("server_sample")
                if prev is not None and prev == k and not self.lockstep:
                    self.stats.repeated_samples += 1
                cur["server_sample"] = k
                self.watch.counter(self._n, k)
                if self._n == 0 and self.first_server_sample is None:
                    self.first_server_sample = k
        why = self.watch.reading(self._n, m)
        if why is not None:
            cur["restart"] = why
            self._event(f"sample {self._n}: estimate restarted from the measurements (after: {why})")
        self.timing.sync(cur)
        return Reading(self.t, m, groups["outputs"], groups["measurements_true"], groups["states"], groups["theta"], restart=why is not None)

    def _miss(self, kind: str) -> Reading:
        """Sample n could not be read (``kind`` of :data:`rkctl.rig.timing.MISS_KINDS`): its measurements are missing."""
        cur = self._cur
        cur["miss"] = kind
        cur["link"] = int(self.link.connected)
        if kind == "link":
            self.stats.mark_gap(self._n, time.monotonic())
        else:
            self._event(f"sample {self._n}: deadline missed ({kind})")
        m = [math.nan] * self.nm
        self.watch.reading(self._n, m)
        self.timing.sync(cur)
        return Reading(self.t, m)

    def fallback_command(self, lost: bool = False) -> list[float]:
        """The command of a sample that cannot be controlled: the safe input, or the last good command [input units].

        Parameters
        ----------
        lost : bool
            The connection is lost (the plant's ``lost_connection`` policy), rather than a deadline missed (``fallback``).
        """
        policy = self.safety.lost_connection if lost else self.safety.fallback
        return list(self.safety.u_safe) if policy == "safe" else list(self._last_good)

    def _send(self, u: Sequence[float], timeout: float, step: bool) -> None:
        raw = [r.to_server(v) for r, v in zip(self.mapping.nodes("inputs"), u) if r is not None]
        self.link.call(self._session.write(raw, step), timeout)
        self._last_sent = list(u)

    def _apply_fallback(self) -> list[float]:
        """Record the fallback for this sample and try to put it on the plant (best effort, within the io timeout)."""
        cur = self._cur
        fb = self.fallback_command(lost=cur["miss"] == "link")
        cur["fallback"] = 1
        self.stats.fallback_samples += 1
        if self.link.connected and self._last_sent != fb:
            try:
                self._send(fb, min(self.options.io_timeout, max(self.period, 0.05)), step=self.lockstep)
                self.stats.fallback_writes += 1
            except Fatal as exc:
                self.link.fatal = str(exc)
            except KeyboardInterrupt:
                raise
            except BaseException as exc:
                self._lose(_one_line(exc))
        return fb

    def _command(self, u: Sequence[float]) -> list[float] | None:
        """Send u in time; returns the fallback applied instead when it could not be (a miss is recorded)."""
        cur = self._cur
        t_w = time.monotonic()
        timeout = self.options.io_timeout if self.lockstep else min(cur["_deadline"] - t_w, self.options.io_timeout)
        try:
            self._send(u, timeout, step=self.lockstep)
            self.link.last_ok = time.monotonic()
            cur["write_ms"] = 1e3 * (self.link.last_ok - t_w)
            if cur["_step"] is not None:  # from the server's step to the command acknowledged
                cur["latency_ms"] = 1e3 * (self.link.last_ok - cur["_step"])
                if cur["latency_ms"] > 1e3 * (self.options.phase + self.options.budget) * self.period:
                    cur["miss"] = "stale"  # in time by the client's clock, but for a step the server took long ago
                    self._event(f"sample {self._n}: deadline missed (stale: {cur['latency_ms']:.1f} ms after the server's step)")
            self._last_good = list(u)
            return None
        except Deadline:
            cur["write_ms"] = 1e3 * (time.monotonic() - t_w)
            if time.monotonic() - self.link.last_ok >= self.options.io_timeout:
                cur["miss"] = "link"
                self.stats.mark_gap(self._n, time.monotonic())
                self._lose(f"no answer for {self.options.io_timeout:g} s")
            else:
                cur["miss"] = "write"
                self._event(f"sample {self._n}: deadline missed (write)")
            return self._apply_fallback()
        except Fatal as exc:
            self.link.fatal = str(exc)
            cur["miss"] = "link"
            return self.fallback_command(lost=True)
        except KeyboardInterrupt:
            raise
        except BaseException as exc:
            cur["write_ms"] = 1e3 * (time.monotonic() - t_w)
            cur["miss"] = "link"
            self.stats.mark_gap(self._n, time.monotonic())
            self._lose(_one_line(exc))
            return self._apply_fallback()

    def write(self, u: Sequence[float]) -> list[float] | None:
        """Send u[n] (lockstep: and step the server); returns the fallback command when it was applied instead.

        Parameters
        ----------
        u : sequence (nu,)
            The controller's command [input units].
        """
        cur = self._cur
        now = time.monotonic()
        if "_read_done" in cur:
            cur["compute_ms"] = 1e3 * (now - cur["_read_done"])
        applied: list[float] | None = None
        try:
            if cur["miss"]:
                applied = self._apply_fallback()
            elif now > cur["_deadline"]:
                cur["miss"] = "compute"
                self._event(f"sample {self._n}: deadline missed (compute, {cur['compute_ms']:.1f} ms)")
                applied = self._apply_fallback()
            else:
                applied = self._command(u)
            cur["cycle_ms"] = 1e3 * (time.monotonic() - cur["_start"])
            cur["link"] = int(self.link.connected) if cur["miss"] != "link" else 0
            self.timing.sync(cur)
        finally:
            self._n += 1
        if applied is not None and list(applied) == [float(v) for v in u]:
            return None
        return applied

    def command_on_server(self) -> list[float]:
        """The command the server's input nodes hold now [input units] (one read; ``RigError`` if it fails)."""
        try:
            dvs = self.link.call(self._session.read_inputs(), self.options.io_timeout)
        except (Deadline, Exception) as exc:
            raise RigError(f"{self.endpoint}: cannot read the inputs ({type(exc).__name__})") from None
        refs = [r for r in self.mapping.nodes("inputs") if r is not None]
        return [r.to_plant(float(dv.Value.Value)) if dv.StatusCode.is_good() else math.nan for r, dv in zip(refs, dvs)]

    def close(self, write_safe: bool = True) -> None:
        """Write the safe input (if connected), close the session, stop the helper thread. Idempotent.

        Parameters
        ----------
        write_safe : bool
            Send the plant's safe input first (default; a run always ends with it).
        """
        if self._closed:
            return
        self._closed = True
        self.link.closed = True
        if self.link.connected and write_safe:
            try:
                raw = [r.to_server(v) for r, v in zip(self.mapping.nodes("inputs"), self.safety.u_safe) if r is not None]
                self.link.call(self._session.write(raw, False), min(self.options.io_timeout, 2.0))
                self.safe_written = True
            except BaseException:
                self.safe_written = False
        self.link.close()

    @property
    def quantisation(self) -> list[float | None]:
        """Each measurement's resolution [measurement unit]: the mapping's ``quantum`` or 1 server unit of an integer tag, else None."""
        return self._session.quantisation(self.nm)

    # -- what happened ------------------------------------------------------------------
    def timing_columns(self, samples: int) -> dict[str, np.ndarray]:
        """Per-sample timing of the first ``samples`` samples, as columns (:data:`rkctl.rig.timing.TIMING_COLUMNS`)."""
        return self.timing.columns(samples)

    def start(self) -> dict[str, Any]:
        """Where the run started: reset asked for, the server's sample counter at the first reading, and so from its start.

        ``from_start`` is True when the plant was at its sample 0 (a fresh or a reset plant-server), False when it had
        run before (its state is wherever that left it: a second ``rkctl connect`` without ``--reset``), None when the
        server has no sample counter (a PLC: nothing tells).
        """
        k = self.first_server_sample
        return {"reset": bool(self.options.reset), "server_sample": k,
                "from_start": (k == 0) if k is not None else (True if self.options.reset else None)}

    def summary(self, samples: int) -> dict[str, Any]:
        """The rig section of ``summary.json``: mode, deadline misses, gaps, reconnects, latencies [ms]."""
        self.stats.reconnects = self.link.reconnects
        return {
            "endpoint": self.endpoint,
            "mode": "lockstep" if self.lockstep else "realtime",
            "speed": None if self.lockstep else self.speed,
            "period_s": self.period if not self.lockstep else None,
            "budget_s": None if self.lockstep else self.options.budget * self.period,
            "max_age_s": self.max_age,
            "quantisation": self.quantisation,
            "mapping": self.mapping.source,
            "security": self.security.mode,
            "user": self._session.user,
            "fallback": self.safety.fallback,
            "lost_connection": self.safety.lost_connection,
            "u_safe": list(self.safety.u_safe),
            **self.timing.figures(samples, self.stats),
            **self.watch.summary(samples),
            "safe_input_written": self.safe_written,
            "start": self.start(),
            "stopped": self.stopped_reason,
            "events": self.stats.events[:200],
        }

