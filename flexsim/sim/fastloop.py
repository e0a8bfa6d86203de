"""The control loop of :func:`flexsim.sim.simulation.simulate` in C, for the MuJoCo plant.

Per cycle the Python loop does a dozen small numpy copies and calls around one ``mj_step``
(about 12 us of interpreter time per 400 us cycle, a third of the cycle's cost). This module
generates one C file holding the controller's CasADi code and a loop that does the same thing in
the same order (sample with delay and noise -> controller -> command into ``data.ctrl`` ->
``mj_step`` -> logs), compiles it once (cached like every generated library,
:func:`flexsim.codegen.library.compile_library`) and calls it through ctypes for a chunk of cycles
at a time; between chunks the plant's own instability check runs, as in the Python loop. MuJoCo is
called through its C API (the function pointers of the ``libmujoco`` the bindings loaded, the
``MjModel``/``MjData`` addresses), and every array is the same numpy buffer the Python loop would
write, so the two loops give identical results (tested bit for bit).
"""

from __future__ import annotations

import ctypes
import glob
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import mujoco
import numpy as np
from numpy.typing import NDArray

from flexsim.codegen.library import compile_library, generated_source
from flexsim.infra.errors import InputError
from flexsim.sim.loop_interface import CONTROL_LOG, GAINS, MEASUREMENT, REFERENCE, SAMPLE, c_defines

__all__ = ["CompiledCycles", "LoopInputs", "compiled_cycles"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LoopInputs:
    """What :func:`flexsim.sim.simulation.simulate` hands a plant's compiled loop: the sensor delay
    in cycles, the reference rows (n, REFERENCE), the controller's runtime parameters per cycle (n,
    GAINS: a gain schedule, so an adaptation's blend runs in the loop), the noise (n, MEASUREMENT)
    or None, the start sample y0 (SAMPLE,), the controller's bound buffers (y, r, gains, x_f /
    u_motor, log, x_f_next) and the (n, CONTROL_LOG) controller log
    (:mod:`flexsim.sim.loop_interface`)."""

    delay: int
    references: FloatArray
    gains: FloatArray
    noise: FloatArray | None
    y0: FloatArray
    inputs: list[FloatArray]
    outputs: list[FloatArray]
    log: FloatArray


_LOOP_SOURCE = r"""
/* ---- flexsim: the control loop of flexsim.sim.simulation.simulate (appended to the controller;
the
   FLEXSIM_<LAYOUT>_SIZE constants come from flexsim.sim.loop_interface) ---- */
#include <string.h>
typedef void (*flexsim_mj_fn)(const void* m, void* d);

typedef struct {
  const void* model; void* data; flexsim_mj_fn step; flexsim_mj_fn forward;
  long long substeps, delay, nx, nv, nq;
  const double* R;      /* (n, REFERENCE) reference rows */
  const double* G;      /* (n, GAINS) the controller's runtime parameters per cycle */
  const double* noise;  /* (n, MEASUREMENT) sensor noise or NULL */
  const double* y0;     /* (SAMPLE,) the sample at the start state */
  double* y; double* r; double* xf;                        /* controller inputs */
  double* ctrl; double* log; double* xf_next;             /* controller outputs */
  const double* sensordata; const double* spring; const double* tcp; const double* qpos;
  double* S; double* L; double* P; double* TCP; double* Q;  /* logs; Q may be NULL */
} flexsim_loop;

CASADI_SYMBOL_EXPORT void flexsim_cycles(const flexsim_loop* a, long long k0, long long k1) {
  const casadi_real* arg[FLEXSIM_SZ_ARG];
  casadi_real* res[FLEXSIM_SZ_RES];
  casadi_int iw[FLEXSIM_SZ_IW + 1];
  casadi_real w[FLEXSIM_SZ_W + 1];
  long long k, i, j;
  for (k = k0; k < k1; ++k) {
    const double* s;
    if (a->delay == 0) {
      a->forward(a->model, a->data);
      s = a->sensordata;
    } else {
      s = k >= a->delay ? a->S + (k - a->delay) * FLEXSIM_SAMPLE_SIZE : a->y0;
    }
    if (a->noise) {
      for (i = 0; i < FLEXSIM_MEASUREMENT_SIZE; ++i)
        a->y[i] = s[i] + a->noise[k * FLEXSIM_MEASUREMENT_SIZE + i];
    } else {
      memcpy(a->y, s, FLEXSIM_MEASUREMENT_SIZE * sizeof(double));
    }
    memcpy(a->r, a->R + k * FLEXSIM_REFERENCE_SIZE, FLEXSIM_REFERENCE_SIZE * sizeof(double));
    arg[0] = a->y; arg[1] = a->r; arg[2] = a->G + k * FLEXSIM_GAINS_SIZE; arg[3] = a->xf;
    res[0] = a->ctrl; res[1] = a->log; res[2] = a->xf_next;
    FLEXSIM_CTL(arg, res, iw, w, 0);
    memcpy(a->xf, a->xf_next, a->nx * sizeof(double));
    memcpy(a->L + k * FLEXSIM_CONTROL_LOG_SIZE, a->log, FLEXSIM_CONTROL_LOG_SIZE * sizeof(double));
    if (a->Q) memcpy(a->Q + k * a->nq, a->qpos, a->nq * sizeof(double));
    a->step(a->model, a->data);  /* its forward pass is at t_k: sensors, springs, sites */
    memcpy(a->S + k * FLEXSIM_SAMPLE_SIZE, a->sensordata, FLEXSIM_SAMPLE_SIZE * sizeof(double));
    memcpy(a->P + k * a->nv, a->spring, a->nv * sizeof(double));
    memcpy(a->TCP + k * 3, a->tcp, 3 * sizeof(double));
    for (j = 1; j < a->substeps; ++j) a->step(a->model, a->data);
  }
}
"""

_P = ctypes.c_void_p
_LL = ctypes.c_longlong


class _Loop(ctypes.Structure):
    _fields_ = [  # the order of flexsim_loop
        *((n, _P) for n in ("model", "data", "step", "forward")),
        *((n, _LL) for n in ("substeps", "delay", "nx", "nv", "nq")),
        *(
            (n, _P)
            for n in (
                "R",
                "G",
                "noise",
                "y0",
                "y",
                "r",
                "xf",
                "ctrl",
                "log",
                "xf_next",
                "sensordata",
                "spring",
                "tcp",
                "qpos",
                "S",
                "L",
                "P",
                "TCP",
                "Q",
            )
        ),
    ]


def _mujoco_functions() -> tuple[int, int]:
    """Addresses of ``mj_step`` and ``mj_forward`` in the libmujoco the bindings use."""
    libs = glob.glob(os.path.join(os.path.dirname(mujoco.__file__), "libmujoco.so*"))
    if not libs:
        raise OSError("libmujoco not found next to the mujoco bindings")
    lib = ctypes.CDLL(libs[0])  # already loaded by the bindings: the same copy
    step = ctypes.cast(lib.mj_step, ctypes.c_void_p).value
    forward = ctypes.cast(lib.mj_forward, ctypes.c_void_p).value
    assert step is not None and forward is not None
    return step, forward


#: loaded loop libraries by the controller's serialised function: generating and hashing the C
#: source to find the cached library costs milliseconds per run, this lookup microseconds
_LOADED: dict[str, ctypes.CDLL | None] = {}


def _library(ctl: ca.Function) -> ctypes.CDLL | None:
    key = ctl.serialize()
    if key not in _LOADED:
        _LOADED[key] = _build_library(ctl)
    return _LOADED[key]


def _build_library(ctl: ca.Function) -> ctypes.CDLL | None:
    n_in = [ctl.size1_in(i) for i in range(ctl.n_in())]
    n_out = [ctl.size1_out(j) for j in range(ctl.n_out())]
    want_in, want_out = [MEASUREMENT.size, REFERENCE.size], [3, CONTROL_LOG.size]
    if len(n_in) != 4 or len(n_out) != 3 or n_in[:2] != want_in or n_out[:2] != want_out:
        raise InputError(
            f"{ctl.name()}: not a controller step (y {want_in[0]}, r {want_in[1]}, gains, x_f) "
            f"-> (u_motor 3, log {want_out[1]}, x_f_next); got inputs {n_in}, outputs {n_out}"
        )
    defs = (
        f"#define FLEXSIM_CTL {ctl.name()}\n#define FLEXSIM_SZ_ARG {ctl.sz_arg()}\n"
        f"#define FLEXSIM_SZ_RES {ctl.sz_res()}\n#define FLEXSIM_SZ_IW {ctl.sz_iw()}\n"
        f"#define FLEXSIM_SZ_W {ctl.sz_w()}\n" + c_defines()
    )
    lib = compile_library(f"loop_{ctl.name()}", generated_source([ctl]) + defs + _LOOP_SOURCE)
    if lib is None:
        return None
    cdll = ctypes.CDLL(str(lib))
    cdll.flexsim_cycles.argtypes = [ctypes.POINTER(_Loop), _LL, _LL]
    cdll.flexsim_cycles.restype = None
    return cdll


class CompiledCycles:
    """Run cycles [k0, k1) of the loop in C: ``cycles(k0, k1)``. Holds every array it points to."""

    def __init__(self, lib: ctypes.CDLL, loop: _Loop, keep: list[Any]) -> None:
        self._fn = lib.flexsim_cycles
        self._loop = loop
        self._keep = keep  # the numpy arrays behind the pointers stay alive with this object

    def __call__(self, k0: int, k1: int) -> None:
        self._fn(ctypes.byref(self._loop), k0, k1)


def _ptr(a: FloatArray | None, keep: list[Any], shape: tuple[int, ...] | None = None) -> int | None:
    if a is None:
        return None
    if a.dtype != np.float64 or not a.flags["C_CONTIGUOUS"] or (shape and a.shape != shape):
        raise InputError(
            f"compiled loop: need a C-contiguous float64 array of shape {shape}, "
            f"got {a.dtype} {a.shape}"
        )
    keep.append(a)
    return int(a.ctypes.data)


def compiled_cycles(
    ctl: ca.Function,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    io: LoopInputs,
    *,
    substeps: int,
    views: dict[str, FloatArray],
    logs: dict[str, FloatArray | None],
) -> Callable[[int, int], None] | None:
    """The C loop over ``model``/``data`` with the controller ``ctl`` (its CasADi function),
    or None without a C compiler (the caller then runs its Python loop).

    ``io`` comes from the simulator (u_motor is bound to ``data.ctrl``), ``views`` are MuJoCo's
    arrays (sensordata, spring, tcp, qpos), ``logs`` the plant's logs (S, P, TCP, Q or None)."""
    lib = _library(ctl)
    if lib is None:
        return None
    step, forward = _mujoco_functions()
    references, noise, y0 = io.references, io.noise, io.y0
    n = len(references)
    keep: list[Any] = [model, data]
    y, r, _, xf = io.inputs
    u, log_out, xf_next = io.outputs
    nx = len(xf)
    loop = _Loop(
        model=model._address,
        data=data._address,
        step=step,
        forward=forward,
        substeps=substeps,
        delay=io.delay,
        nx=nx,
        nv=model.nv,
        nq=model.nq,
        R=_ptr(references, keep, (n, REFERENCE.size)),
        G=_ptr(io.gains, keep, (n, GAINS.size)),
        noise=_ptr(noise, keep, (n, MEASUREMENT.size)),
        y0=_ptr(y0, keep, (SAMPLE.size,)),
        y=_ptr(y, keep, (MEASUREMENT.size,)),
        r=_ptr(r, keep, (REFERENCE.size,)),
        xf=_ptr(xf, keep, (nx,)),
        ctrl=_ptr(u, keep, (3,)),
        log=_ptr(log_out, keep, (CONTROL_LOG.size,)),
        xf_next=_ptr(xf_next, keep, (nx,)),
        sensordata=_ptr(views["sensordata"], keep, (SAMPLE.size,)),
        spring=_ptr(views["spring"], keep, (model.nv,)),
        tcp=_ptr(views["tcp"], keep, (3,)),
        qpos=_ptr(views["qpos"], keep, (model.nq,)),
        S=_ptr(logs["S"], keep, (n, SAMPLE.size)),
        L=_ptr(io.log, keep, (n, CONTROL_LOG.size)),
        P=_ptr(logs["P"], keep, (n, model.nv)),
        TCP=_ptr(logs["TCP"], keep, (n, 3)),
        Q=_ptr(logs["Q"], keep, (n, model.nq)),
    )
    return CompiledCycles(lib, loop, keep)
