"""Compiled batched loop steps: one step Function advancing many flights at once.

A closed loop whose blocks are CasADi Functions composes into one *step Function*

    ``x_next, y, ok = step(x, p, w, k)``

of the loop state ``x`` (plant, estimator, controller and actuator states of one flight),
the flight's parameters ``p`` (vehicle, gains, plant draw, trajectory coefficients), the
standard normal samples ``w`` of its sensors and actuators, and the tick counter ``k``. It
returns the next state, a record ``y`` of the tick (commands, measurements, ...) and a health
flag ``ok`` (1 while the flight is fine). :class:`BatchStep` translates such an SX Function
into lane-parallel C (:func:`omnispin.solvers.codegen.simd_body`) inside the harness
``solvers/c/batch_step.c``, which loops over ticks in C and over flights with OpenMP, so many
vehicles, plant draws, noise seeds or trajectories fly in one call. The same step runs on
CasADi's virtual machine (:meth:`BatchStep.run` with ``backend="casadi"``) as a reference.

**Noise** is generated from counters, not from a stream (:func:`normals`): the samples of
flight ``i`` depend only on its key, the noise group and the sample index, so a flight's
trajectory does not depend on how flights are batched or how a run is split into calls,
and a Python loop can draw exactly the same samples. A :class:`NoiseGroup` draws ``count``
normals whenever its sample index ``(k * numerator + offset) // denominator`` changes:
``denominator = 20`` gives a 50 Hz motion-capture sample held over twenty 1 kHz ticks.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from importlib import resources

import casadi as ca
import numpy as np
from omnispin.solvers.codegen import (
    CFLAGS,
    LANES,
    calls_functions,
    compile_library,
    simd_body,
)

__all__ = ["BatchRun", "BatchStep", "NoiseGroup", "flight_keys", "normals"]

_MASK = np.uint64(0xFFFFFFFFFFFFFFFF)


@dataclass(frozen=True)
class NoiseGroup:
    """Standard normal samples drawn together, at one rate.

    Attributes
    ----------
    name
        What the samples are for, e.g. ``"mocap"``.
    count
        Normals per sample.
    numerator, offset, denominator
        The group's sample index at tick ``k`` is ``(k * numerator + offset) //
        denominator``; a new sample is drawn whenever it changes.
    salt
        64-bit salt mixed into the flight key (0: the key itself), separating the groups.

    Examples
    --------
    A 50 Hz motion-capture sample held over twenty 1 kHz ticks: ticks 0-19 share sample 0,
    and one second of ticks draws 50 samples:

    >>> import numpy as np
    >>> mocap = NoiseGroup("mocap", count=3, denominator=20)
    >>> mocap.sample_index(0), mocap.sample_index(19), mocap.sample_index(20)
    (0, 0, 1)
    >>> np.unique(mocap.sample_index(np.arange(1000))).size
    50
    >>> NoiseGroup("imu", count=0)
    Traceback (most recent call last):
    ...
    ValueError: noise group 'imu': counts and rates must be positive
    """

    name: str
    count: int
    numerator: int = 1
    offset: int = 0
    denominator: int = 1
    salt: int = 0

    def __post_init__(self) -> None:
        if self.count < 1 or self.numerator < 1 or self.offset < 0 or self.denominator < 1:
            raise ValueError(f"noise group {self.name!r}: counts and rates must be positive")

    def sample_index(self, tick: int | np.ndarray) -> int | np.ndarray:
        """Sample index of the group at ``tick``."""
        return (tick * self.numerator + self.offset) // self.denominator


def _mix64(z: np.ndarray) -> np.ndarray:
    """SplitMix64 finaliser (wrapping uint64 arithmetic), as in the C harness."""
    with np.errstate(over="ignore"):
        z = (z + np.uint64(0x9E3779B97F4A7C15)) & _MASK
        z = ((z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)) & _MASK
        z = ((z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)) & _MASK
        return z ^ (z >> np.uint64(31))


def flight_keys(seed: int, flight_ids: np.ndarray) -> np.ndarray:
    """Per-flight noise keys ``mix(seed ^ mix(id))`` (uint64).

    Examples
    --------
    A flight's key depends only on the seed and its own id, not on the batch it is in:

    >>> import numpy as np
    >>> keys = flight_keys(1, np.arange(4))
    >>> keys.dtype, np.unique(keys).size
    (dtype('uint64'), 4)
    >>> bool(flight_keys(1, [2])[0] == keys[2]), bool(np.all(flight_keys(2, np.arange(4)) != keys))
    (True, True)
    """
    ids = np.asarray(flight_ids, dtype=np.uint64)
    return _mix64(np.uint64(seed) ^ _mix64(ids))


def group_keys(keys: np.ndarray, group: NoiseGroup) -> np.ndarray:
    """The keys a group draws with: ``mix(key ^ salt)``, or the keys when the salt is 0."""
    keys = np.asarray(keys, dtype=np.uint64)
    return _mix64(keys ^ np.uint64(group.salt)) if group.salt else keys


def normals(keys: np.ndarray, group: NoiseGroup, sample: int) -> np.ndarray:
    """The ``(count, N)`` standard normals of one sample of ``group`` for N flights.

    Normal pair ``j`` is the Box-Muller transform of ``mix(key + 2c)``, ``mix(key + 2c + 1)``
    with ``c = pairs * sample + j`` and ``key`` the group key, the sine taken from the cosine
    as in the C harness.

    Examples
    --------
    A flight draws the same samples alone as in a batch, and over many flights the samples
    have mean 0 and standard deviation 1:

    >>> import numpy as np
    >>> mocap = NoiseGroup("mocap", count=3, denominator=20)
    >>> keys = flight_keys(1, np.arange(4))
    >>> w = normals(keys, mocap, 5)
    >>> w.shape, bool(np.array_equal(normals(keys[2:3], mocap, 5)[:, 0], w[:, 2]))
    ((3, 4), True)
    >>> many = normals(flight_keys(0, np.arange(20000)), NoiseGroup("imu", count=2), 0)
    >>> many.shape, round(float(many.mean()), 1), round(float(many.std()), 2)
    ((2, 20000), 0.0, 1.0)
    """
    keys = group_keys(keys, group)
    pairs = (group.count + 1) // 2
    values = []
    with np.errstate(over="ignore"):
        for j in range(pairs):
            c = np.uint64(2 * (pairs * int(sample) + j))
            h1 = _mix64((keys + c) & _MASK)
            h2 = _mix64((keys + c + np.uint64(1)) & _MASK)
            u1 = ((h1 >> np.uint64(11)).astype(float) + 0.5) * 2.0**-53
            u2 = ((h2 >> np.uint64(11)).astype(float) + 0.5) * 2.0**-53
            r = np.sqrt(-2.0 * np.log(u1))
            cos = np.cos(2 * np.pi * u2)
            sin = np.sqrt(np.maximum(1.0 - cos**2, 0.0)) * np.where(u2 < 0.5, 1.0, -1.0)
            values += [r * cos, r * sin]
    return np.array(values[: group.count])


def _dense(step: ca.Function) -> ca.Function:
    """``step`` with dense outputs: the kernels write every entry, structural zeros too."""
    if all(step.sparsity_out(i).is_dense() for i in range(step.n_out())):
        return step
    sym = ca.SX if step.is_a("SXFunction") else ca.MX
    args = [sym.sym(step.name_in(i), step.sparsity_in(i)) for i in range(step.n_in())]
    outputs = [ca.densify(o) for o in step.call(args)]
    options = {"cse": True, "live_variables": False} if sym is ca.SX else {}
    return ca.Function(step.name(), args, outputs, step.name_in(), step.name_out(), options)


@dataclass(frozen=True)
class BatchRun:
    """Result of :meth:`BatchStep.run`.

    Attributes
    ----------
    state
        Loop states after the last tick, (B, NX); a stopped flight keeps its last good state.
    alive
        Whether each flight stayed finite and healthy, (B,).
    records
        ``(x, y)`` after every ``stride``-th tick, (R, B, NX + NY), or ``y`` alone (R, B, NY)
        when the run was asked not to record the state; ``y`` is NaN once a flight has
        stopped.

    Examples
    --------
    Two ramps ``x <- x + p`` that are healthy while ``x <= 2``, recorded every fifth tick:
    the fast one fails on its fifth tick, keeps its last good state 2 and records NaN:

    >>> import casadi as ca
    >>> import numpy as np
    >>> x, p, w, k = ca.SX.sym("x"), ca.SX.sym("p"), ca.SX.sym("w", 0), ca.SX.sym("k")
    >>> ramp = ca.Function("ramp", [x, p, w, k], [x + p, x + p, x + p <= 2])
    >>> run = BatchStep(ramp, [], "ramp").run(np.zeros(2), [[0.1], [0.5]], flight_keys(0, [0, 1]),
    ...                                      10, stride=5, backend="casadi")
    >>> run.alive.tolist(), run.state.ravel().round(3).tolist(), run.records.shape  # (R, B, 2)
    ([True, False], [1.0, 2.0], (2, 2, 2))
    >>> run.records[:, :, 1].round(3)  # y of each record (rows) and flight (columns)
    array([[0.5, nan],
           [1. , nan]])
    """

    state: np.ndarray
    alive: np.ndarray
    records: np.ndarray


class BatchStep:
    """A loop step Function compiled to lane-parallel C (or run on CasADi's VM).

    An SX step is translated instruction by instruction into a loop over :data:`LANES`
    flights that the compiler vectorises (with ``-ffast-math`` for the vector math library).
    Any other Function (e.g. an MX step whose blocks keep matrix operations on a GP's
    training data) is written by CasADi's code generator and called once per flight and tick
    from the same harness, compiled without ``-ffast-math``.

    Parameters
    ----------
    step
        Function ``(x, p, w, k) -> (x_next, y, ok)`` with column-vector inputs and outputs;
        ``w`` holds the noise groups' samples in declaration order.
    noise
        The noise groups; their counts must add up to the size of ``w``.
    name
        Name of the compiled library (cached on disk by the hash of its source).

    Examples
    --------
    A random walk ``x <- x + p w`` of three flights on CasADi's virtual machine (no C
    compiled) is the walk a Python loop computes from the same noise:

    >>> import casadi as ca
    >>> import numpy as np
    >>> x, p, w, k = ca.SX.sym("x"), ca.SX.sym("p"), ca.SX.sym("w"), ca.SX.sym("k")
    >>> walk = ca.Function("walk", [x, p, w, k], [x + p * w, x, ca.fabs(x) < 3])
    >>> batch = BatchStep(walk, [NoiseGroup("kick", count=1)], "walk")
    >>> keys = flight_keys(0, np.arange(3))
    >>> run = batch.run(np.zeros(3), 0.5, keys, 10, backend="casadi")
    >>> state = np.zeros(3)
    >>> for tick in range(10):
    ...     state = state + 0.5 * batch.noise_samples(keys, tick)[0]
    >>> bool(np.allclose(run.state.ravel(), state)), run.alive.tolist()
    (True, [True, True, True])
    >>> BatchStep(walk, [], "walk")
    Traceback (most recent call last):
    ...
    ValueError: the noise groups give 0 samples, the step takes w of size 1
    """

    def __init__(self, step: ca.Function, noise: Sequence[NoiseGroup], name: str) -> None:
        if step.n_in() != 4 or step.n_out() != 3:
            raise ValueError("a batched step is (x, p, w, k) -> (x_next, y, ok)")
        self.step = _dense(step)
        self.noise = tuple(noise)
        self.name = name
        self.nx = step.numel_in(0)
        self.np = step.numel_in(1)
        self.nw = step.numel_in(2)
        self.ny = step.numel_out(1)
        if step.numel_out(0) != self.nx or step.numel_in(3) != 1 or step.numel_out(2) != 1:
            raise ValueError("x_next must match x, and k and ok must be scalars")
        if sum(g.count for g in self.noise) != self.nw:
            raise ValueError(f"the noise groups give {sum(g.count for g in self.noise)} "
                             f"samples, the step takes w of size {self.nw}")

    @cached_property
    def _kernel(self) -> ctypes._CFuncPtr:
        template = resources.files("omnispin.solvers").joinpath("c/batch_step.c").read_text()
        keys, draws, first = [], [], 0
        for g, group in enumerate(self.noise):
            keys.append(
                f"    uint64_t key{g}[LANES]; int64_t last{g} = -1;\n"
                f"    for (int l = 0; l < LANES; ++l) {{\n"
                f"      int64_t i = b * LANES + l; if (i >= n) i = n - 1;\n"
                f"      key{g}[l] = salts[{g}] ? mix64(keys[i] ^ salts[{g}]) : keys[i];\n"
                f"    }}"
            )
            draws.append(
                f"      {{ int64_t s = (t * {group.numerator} + {group.offset}) / "
                f"{group.denominator};\n"
                f"        if (s != last{g}) {{ draw_group(key{g}, (uint64_t)s, {first}, "
                f"{group.count}, w); last{g} = s; }} }}"
            )
            first += group.count
        if not self.noise:
            keys.append("    (void)salts; (void)keys;")
        # an SX step that calls Functions (a sampled trajectory's B-splines) is CasADi's C
        if self.step.is_a("SXFunction") and not calls_functions(self.step):
            body, generated = simd_body(
                self.step, ["in0", "in1", "in2", "in3"], ["out0", "out1", "out2"]
            ), ""
            flags = CFLAGS
        else:
            body, generated = self._generated_body()
            flags = tuple(f for f in CFLAGS if f != "-ffast-math")
        source = (
            template.replace("@LANES@", str(LANES))
            .replace("@NX@", str(self.nx))
            .replace("@NP@", str(self.np))
            .replace("@NW@", str(self.nw))
            .replace("@NY@", str(self.ny))
            .replace("@KEYS@", "\n".join(keys))
            .replace("@NOISE@", "\n".join(draws))
            .replace("@BODY@", body)
            .replace("@GENERATED@", generated)
        )
        lib = compile_library(source, self.name, flags=flags)
        run = lib.omnispin_batch_run
        i64, ptr = ctypes.c_int64, ctypes.c_void_p
        run.argtypes = [i64, i64, i64, i64, i64, ptr, ptr, ptr, ptr, ptr, ptr]
        run.restype = None
        return run

    def _generated_body(self) -> tuple[str, str]:
        """CasADi's C of the step, and a lane loop calling it once per flight."""
        f = self.step
        name = "omnispin_generated_step"
        args = [ca.MX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(4)]
        renamed = ca.Function(name, args, f(*args))
        generator = ca.CodeGenerator(name, {"with_header": False, "casadi_int": "long long int"})
        generator.add(renamed)
        generated = generator.dump()
        sizes = (renamed.sz_arg(), renamed.sz_res(), renamed.sz_iw(), renamed.sz_w())
        n_in, n_out = (self.nx, self.np, self.nw, 1), (self.nx, self.ny, 1)
        lines = [
            f"  const casadi_real* arg[{sizes[0] + 1}]; casadi_real* res[{sizes[1] + 1}];",
            f"  casadi_int iw[{sizes[2] + 1}]; casadi_real work[{sizes[3] + 1}];",
            *(f"  casadi_real a{i}[{max(n, 1)}];" for i, n in enumerate(n_in)),
            *(f"  casadi_real r{i}[{max(n, 1)}];" for i, n in enumerate(n_out)),
            "  for (int l = 0; l < LANES; ++l) {",
            *(f"    for (int j = 0; j < {n}; ++j) a{i}[j] = in{i}[j * LANES + l];"
              for i, n in enumerate(n_in)),  # fmt: skip
            *(f"    arg[{i}] = a{i};" for i in range(4)),
            *(f"    res[{i}] = r{i};" for i in range(3)),
            f"    {name}(arg, res, iw, work, 0);",
            *(f"    for (int j = 0; j < {n}; ++j) out{i}[j * LANES + l] = r{i}[j];"
              for i, n in enumerate(n_out)),  # fmt: skip
            "  }",
        ]
        return "\n".join(lines), generated

    def compile(self) -> None:
        """Compile the kernel now (it is otherwise compiled on the first run)."""
        self._kernel  # noqa: B018 (cached property)

    def run(
        self,
        state: np.ndarray,
        params: np.ndarray,
        keys: np.ndarray,
        n_ticks: int,
        *,
        tick0: int = 0,
        stride: int = 1,
        alive: np.ndarray | None = None,
        record_state: bool = True,
        backend: str = "c",
    ) -> BatchRun:
        """Advance B flights by ``n_ticks`` ticks.

        Parameters
        ----------
        state
            Loop states (B, NX) at ``tick0``.
        params
            Flight parameters (B, NP), or (NP,) shared by every flight.
        keys
            Noise keys (B,) (:func:`flight_keys`).
        n_ticks
            Ticks to advance.
        tick0
            Tick counter at the start (the step's input ``k`` and the noise counters).
        stride
            Record every ``stride``-th tick; 0 records nothing.
        alive
            Which flights are still running (B,); all by default.
        record_state
            Record the loop state with each ``y`` (default) or ``y`` alone.
        backend
            ``"c"`` (the compiled kernel) or ``"casadi"`` (CasADi's virtual machine).
        """
        state = np.array(state, dtype=float, order="C").reshape(-1, self.nx)
        n = state.shape[0]
        par = np.asarray(params, dtype=float).reshape(-1, self.np)
        par = np.ascontiguousarray(np.broadcast_to(par, (n, self.np)))
        keys = np.ascontiguousarray(np.asarray(keys, dtype=np.uint64).reshape(n))
        ok = np.ones(n, np.int32) if alive is None else np.asarray(alive, np.int32).copy()
        n_rec = n_ticks // stride if stride > 0 else 0
        nxr = self.nx if record_state else 0
        rec = np.full((max(n_rec, 1), n, nxr + self.ny), np.nan)
        if backend == "c":
            salts = np.array([g.salt for g in self.noise] or [0], dtype=np.uint64)
            self._kernel(
                n, n_ticks, tick0, stride, int(record_state), state.ctypes.data,
                par.ctypes.data, keys.ctypes.data, salts.ctypes.data, ok.ctypes.data,
                rec.ctypes.data,
            )  # fmt: skip
        elif backend == "casadi":
            self._run_casadi(state, par, keys, ok, rec, tick0, n_ticks, stride, nxr)
        else:
            raise ValueError(f"backend must be 'c' or 'casadi', got {backend!r}")
        return BatchRun(state=state, alive=ok.astype(bool), records=rec[:n_rec])

    def noise_samples(self, keys: np.ndarray, tick: int) -> np.ndarray:
        """The noise vector ``w`` (NW, B) of tick ``tick``, as the kernel draws it."""
        keys = np.asarray(keys, dtype=np.uint64).ravel()
        parts = [normals(keys, g, int(g.sample_index(tick))) for g in self.noise]
        return np.vstack(parts) if parts else np.zeros((0, keys.size))

    def _run_casadi(
        self,
        state: np.ndarray,
        par: np.ndarray,
        keys: np.ndarray,
        ok: np.ndarray,
        rec: np.ndarray,
        tick0: int,
        n_ticks: int,
        stride: int,
        nxr: int,
    ) -> None:
        n = state.shape[0]
        f = self.step.map(n)
        for k in range(n_ticks):
            t = tick0 + k
            w = self.noise_samples(keys, t)
            x_next, y, healthy = (np.asarray(a) for a in f(state.T, par.T, w, float(t)))
            bad = ~np.all(np.isfinite(x_next), axis=0) | (healthy.ravel() == 0.0)
            ok &= ~bad
            live = ok.astype(bool)
            state[live] = x_next[:, live].T
            if stride and (k + 1) % stride == 0:
                ri = (k + 1) // stride - 1
                rec[ri, :, :nxr] = state[:, :nxr]
                rec[ri, :, nxr:] = np.where(live[:, None], y.T, np.nan)
