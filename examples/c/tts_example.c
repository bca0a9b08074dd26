/*
 * Calling the generated three-tank kernels from plain C: no CasADi, no Python.
 *
 *   cc -std=c99 -Wall -Wextra -Werror -pedantic -I generated/tts \
 *      examples/c/tts_example.c generated/tts/tts.c -lm -o tts_example
 *   ./tts_example            # prints x_next, A, B, dtheta at the nominal point
 *   ./tts_example h1 h2 h3 u1 u2 az13
 *
 * All memory is static; work sizes come from the tts_*_SZ_* macros.
 */
#include <stdio.h>
#include <stdlib.h>

#include "tts.h"

static void print_vec(const char *name, const casadi_real *v, int n) {
  int i;
  printf("%s", name);
  for (i = 0; i < n; ++i) printf(" %.17g", (double)v[i]);
  printf("\n");
}

int main(int argc, char **argv) {
  /* Inputs: levels [m], pump flows [m^3/s], az13 [-]. */
  casadi_real x[TTS_NX] = {0.29, 0.14, 0.1429};
  casadi_real u[TTS_NU] = {0.752e-4, 0.167e-4};
  casadi_real theta[TTS_NTHETA] = {0.52};
  /* Outputs (column-major). */
  casadi_real x_next[TTS_NX], y_next[TTS_NY];
  casadi_real A[TTS_NX * TTS_NX], B[TTS_NX * TTS_NU], dtheta[TTS_NX * TTS_NTHETA];
  casadi_real Y[TTS_KMAX * TTS_NY], dY[TTS_KMAX * TTS_NY * TTS_NU];
  /* Work vectors, sized by the generated macros (+1 avoids zero-size arrays). */
  const casadi_real *arg[tts_step_jac_SZ_ARG];
  casadi_real *res[tts_step_jac_SZ_RES];
  casadi_int iw[tts_step_jac_SZ_IW + 1];
  casadi_real w[tts_step_jac_SZ_W + 1];
  const casadi_real *parg[tts_predict_5_SZ_ARG];
  casadi_real *pres[tts_predict_5_SZ_RES];
  casadi_int piw[tts_predict_5_SZ_IW + 1];
  casadi_real pw[tts_predict_5_SZ_W + 1];
  int i;

  if (argc == 7) {
    for (i = 0; i < TTS_NX; ++i) x[i] = strtod(argv[1 + i], NULL);
    for (i = 0; i < TTS_NU; ++i) u[i] = strtod(argv[4 + i], NULL);
    theta[0] = strtod(argv[6], NULL);
  } else if (argc != 1) {
    fprintf(stderr, "usage: %s [h1 h2 h3 u1 u2 az13]\n", argv[0]);
    return 2;
  }

  arg[0] = x; arg[1] = u; arg[2] = theta;
  res[0] = x_next; res[1] = y_next;
  if (tts_step(arg, res, iw, w, 0) != 0) return 1;
  print_vec("x_next", x_next, TTS_NX);
  print_vec("y_next", y_next, TTS_NY);

  res[0] = x_next; res[1] = A; res[2] = B; res[3] = dtheta;
  if (tts_step_jac(arg, res, iw, w, 0) != 0) return 1;
  print_vec("A", A, TTS_NX * TTS_NX);
  print_vec("B", B, TTS_NX * TTS_NU);
  print_vec("dtheta", dtheta, TTS_NX * TTS_NTHETA);

  parg[0] = x; parg[1] = u; parg[2] = theta;
  pres[0] = Y; pres[1] = dY;
  if (tts_predict_5(parg, pres, piw, pw, 0) != 0) return 1;
  print_vec("Y5", Y, TTS_KMAX * TTS_NY);
  print_vec("dY5", dY, TTS_KMAX * TTS_NY * TTS_NU);
  return 0;
}
