"""The decoding rules, written once in Python (rkctl.algebra.decode) and once in C (embedded/rkctl_ctrl.c), agree.

A small C program calls the library's decoders (``<model>_ctrl_meas_reason``,
``_saturated``, ``_sensor_state``, ``_sensor_used``) on random inputs read
from stdin; the Python decoders get the same inputs. Both must give the same
answers everywhere, edge values (NaN, inf, bounds, x.5 state codes) included.
A hand-worked table pins the rules themselves.
"""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

from rkctl.algebra.decode import (MEAS_FDI, MEAS_GATE, MEAS_MISSING, MEAS_OK, MEAS_RANGE, measurement_reasons, saturated,
                                  sensor_health)
from rkctl.algebra.fdi import MEMORY
from tests.conftest import GENERATED, REPO as ROOT

PROGRAM = r"""
#include <stdio.h>
#include "rkctl_ctrl.h"
int main(void) {
  char kind[16];
  while (scanf("%15s", kind) == 1) {
    if (kind[0] == 'm') {           /* m fin rng gate mask used */
      double f[3], mask; int used;
      if (scanf("%lf %lf %lf %lf %d", &f[0], &f[1], &f[2], &mask, &used) != 5) return 2;
      printf("%u\n", (unsigned)tts_ctrl_meas_reason(f, mask, used));
    } else if (kind[0] == 's') {    /* s u lo hi */
      double u, lo, hi;
      if (scanf("%lf %lf %lf", &u, &lo, &hi) != 3) return 2;
      printf("%d\n", tts_ctrl_saturated(u, lo, hi));
    } else {                        /* h bias_samples then RKCTL_FDI_STRIDE memory entries */
      double mem[RKCTL_FDI_STRIDE], bias_samples; int i; unsigned char st;
      if (scanf("%lf", &bias_samples) != 1) return 2;
      for (i = 0; i < RKCTL_FDI_STRIDE; ++i) if (scanf("%lf", &mem[i]) != 1) return 2;
      st = tts_ctrl_sensor_state(mem);
      printf("%u %d\n", (unsigned)st, tts_ctrl_sensor_used(mem, st, bias_samples));
    }
  }
  return 0;
}
"""


@pytest.fixture(scope="module")
def decoder(cc, tmp_path_factory):
    d = tmp_path_factory.mktemp("decode")
    (d / "main.c").write_text(PROGRAM)
    exe = d / "decode"
    gen = GENERATED / "tts"
    subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O1", f"-I{gen}", f"-I{ROOT / 'embedded'}",
                    '-DRKCTL_MODEL_HEADER="tts_ctrl.h"', str(d / "main.c"), str(ROOT / "embedded" / "rkctl_ctrl.c"), str(gen / "tts_ctrl.c"),
                    "-lm", "-o", str(exe)], check=True)

    def run(lines: list[str]) -> list[str]:
        out = subprocess.run([str(exe)], input="\n".join(lines) + "\n", capture_output=True, text=True, check=True)
        return out.stdout.split("\n")[:-1]
    return run


def _num(v: float) -> str:
    return "nan" if np.isnan(v) else ("inf" if v == np.inf else "-inf" if v == -np.inf else repr(float(v)))


def test_measurement_reasons_by_hand():
    """Each rule and its order: missing before fdi before range before gate."""
    flags = np.array([[1, 1, 1], [0, 1, 1], [1, 1, 1], [1, 1, 1], [1, 0, 1], [1, 1, 0], [0, 0, 0], [1, 0, 0]], float)
    mask = np.array([1, 1, 0, 1, 1, 1, 1, 1], float)
    used = np.array([1, 1, 1, 0, 1, 1, 0, 0], bool)
    assert measurement_reasons(flags, mask, used).tolist() == [MEAS_OK, MEAS_MISSING, MEAS_MISSING, MEAS_FDI, MEAS_RANGE, MEAS_GATE,
                                                               MEAS_MISSING, MEAS_FDI]
    assert measurement_reasons(flags[None], mask, used[None], np.array([True])).tolist() == [[MEAS_OK] * 8]  # no update at the first


def test_sensor_health_by_hand():
    mem = np.zeros((4, len(MEMORY)))
    mem[:, MEMORY.index("state")] = [0, 1, 1, 3]
    mem[:, MEMORY.index("count")] = [0, 29, 30, 0]
    mem[:, MEMORY.index("bias")] = [0.5, 0.02, 0.02, 0.0]
    codes, offset, used = sensor_health(mem, 30, 1)
    assert codes[:, 0].tolist() == [0, 1, 1, 3]
    assert used[:, 0].tolist() == [True, False, True, False]  # a bias is used once its offset has bias_samples samples
    assert offset[:, 0].tolist() == [0.0, 0.0, 0.02, 0.0]  # and only then corrected


def test_python_and_c_decoders_agree_on_random_inputs(decoder):
    rng = np.random.default_rng(7)
    n = 2000
    special = np.array([0.0, 1.0, -0.0, np.nan, np.inf, -np.inf, 0.5, 2.0])
    flags = np.where(rng.random((n, 3)) < 0.8, rng.choice([0.0, 1.0], (n, 3)), rng.choice(special, (n, 3)))
    mask = np.where(rng.random(n) < 0.8, rng.choice([0.0, 1.0], n), rng.choice(special, n))
    used = rng.random(n) < 0.7
    u = np.where(rng.random(n) < 0.7, rng.uniform(-1, 2, n), rng.choice(special, n))
    lo, hi = rng.choice([0.0, -1.0, 0.5], n), rng.choice([1.0, 0.5, np.inf], n)
    mem = rng.normal(0, 20, (n, len(MEMORY)))
    mem[:, 0] = np.where(rng.random(n) < 0.6, rng.integers(0, 4, n), rng.choice([0.5, 1.5, 2.5, 3.5, -1.0, np.nan, 7.0, 1.49], n))
    mem[:, MEMORY.index("count")] = rng.choice([0.0, 29.0, 30.0, 31.0, np.nan], n)
    bias_samples = rng.choice([1.0, 30.0], n)
    lines = [f"m {' '.join(map(_num, f))} {_num(k)} {int(us)}" for f, k, us in zip(flags, mask, used)]
    lines += [f"s {_num(a)} {_num(b)} {_num(c)}" for a, b, c in zip(u, lo, hi)]
    lines += [f"h {_num(b)} {' '.join(map(_num, row))}" for b, row in zip(bias_samples, mem)]
    out = decoder(lines)
    c_reason = [int(v) for v in out[:n]]
    c_sat = [int(v) for v in out[n:2 * n]]
    c_state = [int(v.split()[0]) for v in out[2 * n:]]
    c_used = [bool(int(v.split()[1])) for v in out[2 * n:]]
    py_reason = [int(measurement_reasons(f[None], [k], [us])[0]) for f, k, us in zip(flags, mask, used)]
    py_sat = [bool(saturated([a], [b], [c])[0]) for a, b, c in zip(u, lo, hi)]
    py = [sensor_health(row, b, 1) for row, b in zip(mem, bias_samples)]
    assert c_reason == py_reason
    assert c_sat == [int(v) for v in py_sat]
    assert c_state == [int(code[0]) for code, _, _ in py]
    assert c_used == [bool(us[0]) for _, _, us in py]
    assert len(set(c_reason)) == 5 and len(set(c_state)) == 4  # every outcome was reached
