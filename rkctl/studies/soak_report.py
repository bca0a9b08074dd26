"""The verdict of a soak run (:func:`rkctl.studies.soak.soak`): counters, extrema and memory, and what went wrong."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

__all__ = ["SoakReport"]


@dataclass
class SoakReport:
    """Outcome of :func:`soak`. Units: P in state unit², θ in its units, u in input units."""

    model: str
    controller: str
    case: str
    samples: int
    seed: int
    mode: str = "object"
    elapsed_s: float = 0.0
    traced_s: float = 0.0  #: part of elapsed_s spent in the traced window
    nonfinite_samples: int = 0
    first_nonfinite: int | None = None
    not_pd_samples: int = 0
    min_cholesky_pivot: float = math.inf
    max_P_diagonal: float = 0.0
    P_bound: float = math.inf  #: what "bounded" means: max(P0 diagonal, (largest state range)²)
    P_eig_min: float = math.inf
    P_eig_max: float = 0.0
    theta_min: list[float] = field(default_factory=list)
    theta_max: list[float] = field(default_factory=list)
    theta_out_of_bounds: int = 0
    u_out_of_bounds: int = 0
    fallback_samples: int = 0
    sensor_alarms: int = 0  #: sensor-FDI episodes (a channel leaving healthy); no sensor is faulty in a soak
    sensor_alarm_samples: int = 0  #: samples with any channel not healthy
    max_abs_error: float = 0.0
    blocks_after_warmup: int = 0
    blocks_at_end: int = 0
    rss_after_warmup_bytes: int | None = None
    rss_at_end_bytes: int | None = None
    traced_window: int = 0
    traced_start_bytes: int | None = None
    traced_at_end_bytes: int | None = None
    traced_peak_bytes: int | None = None
    warmup: int = 0

    @property
    def us_per_sample(self) -> float:
        """Mean wall time per untraced sample [us] (loop, checks and plant included)."""
        return 1e6 * (self.elapsed_s - self.traced_s) / max(self.samples - self.traced_window, 1)

    @property
    def traced_growth_bytes(self) -> int | None:
        """Growth of the :mod:`tracemalloc` size over the traced window [bytes]."""
        if self.traced_start_bytes is None or self.traced_at_end_bytes is None:
            return None
        return self.traced_at_end_bytes - self.traced_start_bytes

    @property
    def block_growth(self) -> int:
        """Growth of ``sys.getallocatedblocks()`` from the end of the warm-up to the end."""
        return self.blocks_at_end - self.blocks_after_warmup

    @property
    def rss_growth_bytes(self) -> int | None:
        if self.rss_after_warmup_bytes is None or self.rss_at_end_bytes is None:
            return None
        return self.rss_at_end_bytes - self.rss_after_warmup_bytes

    def problems(self, *, max_traced_growth: int = 16 * 1024, max_block_growth: int = 200, max_rss_growth: int = 4 * 2**20, max_P: float | None = None) -> list[str]:
        """What went wrong, one line each (empty: the soak passed).

        Parameters
        ----------
        max_traced_growth : int
            Allowed growth of traced memory over the traced window [bytes].
        max_block_growth : int
            Allowed growth of CPython's allocated blocks over the whole run (after the warm-up).
        max_rss_growth : int
            Allowed growth of the resident set size over the whole run [bytes].
        max_P : float, optional
            Bound on the diagonal of P [state unit²] (default :attr:`P_bound`: a variance above the
            squared range of a state means the filter has lost it).
        """
        out = []
        if self.nonfinite_samples:
            out.append(f"{self.nonfinite_samples} samples with a non-finite value (first at n = {self.first_nonfinite})")
        if self.not_pd_samples:
            out.append(f"P not positive definite in {self.not_pd_samples} samples")
        max_P = self.P_bound if max_P is None else max_P
        if not self.max_P_diagonal <= max_P:
            out.append(f"P diagonal reached {self.max_P_diagonal:.3g} > {max_P:.3g}")
        if self.theta_out_of_bounds:
            out.append(f"theta outside its bounds in {self.theta_out_of_bounds} samples")
        if self.u_out_of_bounds:
            out.append(f"u outside its bounds in {self.u_out_of_bounds} samples")
        if self.fallback_samples:
            out.append(f"{self.fallback_samples} non-finite commands replaced by the previous one")
        if self.sensor_alarms:
            out.append(f"{self.sensor_alarms} false sensor-fault alarms ({self.sensor_alarm_samples} samples with a channel not healthy)")
        g = self.traced_growth_bytes
        if g is not None and g > max_traced_growth:
            out.append(f"traced memory grew by {g} bytes over the last {self.traced_window} samples (> {max_traced_growth})")
        if self.block_growth > max_block_growth:
            out.append(f"allocated blocks grew by {self.block_growth} (> {max_block_growth})")
        g = self.rss_growth_bytes
        if g is not None and g > max_rss_growth:
            out.append(f"resident memory grew by {g} bytes (> {max_rss_growth})")
        return out

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["us_per_sample"] = self.us_per_sample
        d["traced_growth_bytes"] = self.traced_growth_bytes
        d["block_growth"] = self.block_growth
        d["rss_growth_bytes"] = self.rss_growth_bytes
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}
