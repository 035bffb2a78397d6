"""C code of the GP compensator for flight computers, its builds and its Python binding.

:func:`write_sources` writes a self-contained C99 package for a :class:`GPModel`:

* ``omnispin_gp.h`` / ``omnispin_gp.c`` -- the API and the solver of
  :mod:`omnispin.solvers.compensation` (GP mean, Jacobian and variance as loops over the
  training points, the projected Levenberg-Marquardt iteration with its fixed cap, the
  acceptance rule and the uncertainty filter); no dynamic memory, no global mutable state, no
  CasADi runtime;
* ``omnispin_gp_config.h`` -- sizes and the default settings (generated);
* ``omnispin_gp_model.h`` -- the model data as ``static const`` arrays (generated);
* ``omnispin_gp_example.c`` + ``omnispin_gp_example_inputs.h`` -- an example ``main`` that flies
  a recorded command sequence and prints every result as exact hexadecimal bit patterns;
* for ``target="cortex-m7"`` also a bare-metal start-up with semihosting
  (``omnispin_startup.c``), the linker scripts of the MPS2 AN500 board
  (``omnispin_gp_mps2_an500.ld``; ``omnispin_gp_footprint.ld`` without a stack, to measure)
  and of the 64 KB flash / 16 KB RAM budget (``omnispin_gp_budget.ld``), and
  ``omnispin_gp_footprint.c``;
* a ``Makefile`` with the same commands for users without Python.

:func:`build` compiles it (through :func:`omnispin.solvers.codegen.compile_c`) with
``-std=c99 -Wall -Wextra -Werror -O2`` and the further warnings of
:data:`STRICT_WARNING_FLAGS` for the host, or with ``arm-none-eabi-gcc -mcpu=cortex-m7
-mfpu=fpv5-d16 -mfloat-abi=hard -O2`` and the same warnings (newlib), and reports code size and
worst stack use (``-fstack-usage -fcallgraph-info=su``). :func:`run_example` runs the example on
the host or under ``qemu-system-arm -M mps2-an500`` with semihosting. :class:`CompiledCompensation`
loads the host build with ctypes, so Python (and
:class:`~omnispin.solvers.compensation.GPCompensator` with ``backend="c"``) runs the very code
that flies. :func:`fuzz` builds the solver with AddressSanitizer and
UndefinedBehaviorSanitizer and feeds it random and non-finite inputs.
"""

from __future__ import annotations

import ctypes
import hashlib
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike
from omnispin.solvers.codegen import (
    CORTEX_M7_LINK_FLAGS,
    DOUBLE_P,
    INT_P,
    STRICT_CORTEX_M7_FLAGS,
    STRICT_HOST_FLAGS,
    STRICT_WARNING_FLAGS,
    WARNING_FLAGS,
    CompileError,
    c_source,
    check_target,
    compile_c,
    example_output,
    mps2_an500_linker_script,
    pointer,
    run_program,
)
from omnispin.solvers.compensation import (
    STATUS_CODES,
    CompensationStep,
    CompensatorSettings,
)
from omnispin.symbolic.errors import ParameterError
from omnispin.symbolic.gp import GPModel

__all__ = [
    "BUDGET_FLASH_BYTES",
    "BUDGET_RAM_BYTES",
    "BuildReport",
    "CompiledCompensation",
    "build",
    "example_sequence",
    "fuzz",
    "model_hash",
    "parse_example_output",
    "run_example",
    "write_sources",
]

_STACK_FLAGS = ("-fstack-usage", "-fcallgraph-info=su")
_SANITIZE_FLAGS = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g", "-O1")

#: The embedded budget for N = 100 points and three GPs (issue: 64 KB flash, 16 KB RAM).
BUDGET_FLASH_BYTES = 64 * 1024
BUDGET_RAM_BYTES = 16 * 1024

_FIXED = {
    "host": ("omnispin_gp.h", "omnispin_gp.c", "omnispin_gp_example.c",
             "omnispin_example_output.h"),
    "cortex-m7": ("omnispin_gp.h", "omnispin_gp.c", "omnispin_gp_example.c",
                  "omnispin_example_output.h",
                  "omnispin_startup.c", "omnispin_gp_footprint.c"),
}
_VARIANCE_MODE = {"exact": 0, "local": 1}


def _c(value: float) -> str:
    """Shortest round-trip decimal of a double, as a C literal."""
    text = repr(float(value))
    if not np.isfinite(value):
        raise ValueError("only finite values can be written as C constants")
    return text


def _c_array(values: np.ndarray, per_line: int = 4) -> str:
    flat = [_c(v) for v in np.asarray(values, dtype=float).ravel()]
    lines = [", ".join(flat[i:i + per_line]) for i in range(0, len(flat), per_line)]
    return "{\n    " + ",\n    ".join(lines) + "\n}"


def _c_matrix(values: np.ndarray) -> str:
    rows = ["{" + ", ".join(_c(v) for v in row) + "}" for row in np.asarray(values, dtype=float)]
    return "{\n    " + ",\n    ".join(rows) + "\n}"


def model_hash(model: GPModel) -> str:
    """SHA-256 (first 16 hex digits) of the model's arrays, written into the generated C.

    Examples
    --------
    The same data give the same hash; another offset, another model and another hash:

    >>> import numpy as np
    >>> X = np.random.default_rng(0).normal(size=(30, 6))
    >>> hyper = dict(output_index=[3], lengthscale=np.full((1, 6), 3.0),
    ...              signal_variance=[0.01], noise_variance=[1e-4])
    >>> def model(offset):
    ...     return GPModel.from_data(X, np.full((30, 1), offset), mean=[offset], **hyper)
    >>> digest = model_hash(model(0.3))
    >>> len(digest), set(digest) <= set("0123456789abcdef")
    (16, True)
    >>> model_hash(model(0.3)) == digest, model_hash(model(0.2)) == digest
    (True, False)
    """
    digest = hashlib.sha256()
    for array in (model.output_index, model.X, model.lengthscale, model.signal_variance,
                  model.noise_variance, model.mean, model.alpha, model.cholesky):
        digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()[:16]


def _packed_columns(chol: np.ndarray) -> np.ndarray:
    """Column-major packed lower triangle: column j holds L[j:, j]."""
    return np.concatenate([chol[j:, j] for j in range(chol.shape[0])])


def _config_header(model: GPModel, settings: CompensatorSettings, include_cholesky: bool,
                   source: str) -> str:
    wmin = settings.wrench_min if settings.use_bounds else (0.0,) * 6
    wmax = settings.wrench_max if settings.use_bounds else (0.0,) * 6
    lines = [
        "/* Generated by omnispin (omav compensation-codegen): sizes and default settings. */",
        "#ifndef OMNISPIN_GP_CONFIG_H",
        "#define OMNISPIN_GP_CONFIG_H",
        f"/* model: {source}, outputs {' '.join(model.output_names)} */",
        f'#define OMNISPIN_GP_MODEL_HASH "{model_hash(model)}"',
        f"#define OMNISPIN_GP_N_POINTS {model.n_points}",
        f"#define OMNISPIN_GP_N_OUTPUTS {model.n_outputs}",
        f"#define OMNISPIN_GP_HAVE_CHOLESKY {int(include_cholesky)}",
        f"#define OMNISPIN_GP_LOCAL_POINTS_MAX {settings.local_points}",
        f"#define OMNISPIN_GP_DEFAULT_FILTER_GAIN {_c(settings.filter_gain)}",
        f"#define OMNISPIN_GP_DEFAULT_SIGMOID_SLOPE {_c(settings.sigmoid_slope)}",
        f"#define OMNISPIN_GP_DEFAULT_SIGMA_THRESHOLD {_c(settings.sigma_threshold)}",
        f"#define OMNISPIN_GP_DEFAULT_ACCEPT_COST {_c(settings.accept_cost)}",
        f"#define OMNISPIN_GP_DEFAULT_GRADIENT_TOLERANCE {_c(settings.gradient_tolerance)}",
        f"#define OMNISPIN_GP_DEFAULT_DAMPING {_c(settings.damping)}",
        f"#define OMNISPIN_GP_DEFAULT_REGULARIZATION {_c(settings.regularization)}",
        f"#define OMNISPIN_GP_DEFAULT_WRENCH_LIMIT {_c(settings.wrench_limit)}",
        f"#define OMNISPIN_GP_DEFAULT_WRENCH_MIN {{{', '.join(_c(v) for v in wmin)}}}",
        f"#define OMNISPIN_GP_DEFAULT_WRENCH_MAX {{{', '.join(_c(v) for v in wmax)}}}",
        f"#define OMNISPIN_GP_DEFAULT_MAX_ITERATIONS {settings.max_iterations}",
        f"#define OMNISPIN_GP_DEFAULT_USE_BOUNDS {int(settings.use_bounds)}",
        f"#define OMNISPIN_GP_DEFAULT_VARIANCE_MODE {_VARIANCE_MODE[settings.variance]}",
        f"#define OMNISPIN_GP_DEFAULT_LOCAL_POINTS {settings.local_points}",
        "#endif /* OMNISPIN_GP_CONFIG_H */",
        "",
    ]
    return "\n".join(lines)


def _model_header(model: GPModel, include_cholesky: bool) -> str:
    parts = [
        "/* Generated by omnispin (omav compensation-codegen): the GP model data (format",
        f" * omnispin-gp-1, hash {model_hash(model)}). Included by omnispin_gp.c only. */",
        "#ifndef OMNISPIN_GP_MODEL_H",
        "#define OMNISPIN_GP_MODEL_H",
        "/* Wrench component (0..5 = F_x F_y F_z M_x M_y M_z) modelled by each GP. */",
        "static const int omnispin_gp_output_index[OMNISPIN_GP_N_OUTPUTS] = {"
        + ", ".join(str(int(i)) for i in model.output_index) + "};",
        "/* Training inputs X (N x 6). */",
        "static const double omnispin_gp_X[OMNISPIN_GP_N_POINTS][6] = "
        + _c_matrix(model.X) + ";",
        "/* 1 / lengthscale^2 of (5.14). */",
        "static const double omnispin_gp_inv_lengthscale2[OMNISPIN_GP_N_OUTPUTS][6] = "
        + _c_matrix(1.0 / np.asarray(model.lengthscale) ** 2) + ";",
        "static const double omnispin_gp_signal_variance[OMNISPIN_GP_N_OUTPUTS] = "
        + _c_array(model.signal_variance) + ";",
        "static const double omnispin_gp_noise_variance[OMNISPIN_GP_N_OUTPUTS] = "
        + _c_array(model.noise_variance) + ";",
        "static const double omnispin_gp_mean[OMNISPIN_GP_N_OUTPUTS] = "
        + _c_array(model.mean) + ";",
        "/* alpha = (K + s^2 I)^-1 (Z - m) of (5.12). */",
        "static const double omnispin_gp_alpha[OMNISPIN_GP_N_OUTPUTS][OMNISPIN_GP_N_POINTS] = "
        + _c_matrix(model.alpha) + ";",
    ]
    if include_cholesky:
        packed = np.array([_packed_columns(c) for c in model.cholesky])
        parts += [
            "/* Cholesky factors L of K + s^2 I, lower triangle packed by columns. */",
            "static const double omnispin_gp_cholesky[OMNISPIN_GP_N_OUTPUTS]"
            "[OMNISPIN_GP_N_POINTS * (OMNISPIN_GP_N_POINTS + 1) / 2] = "
            + _c_matrix(packed) + ";",
        ]
    parts += ["#endif /* OMNISPIN_GP_MODEL_H */", ""]
    return "\n".join(parts)


def _inputs_header(sequence: np.ndarray) -> str:
    return (
        "/* Generated by omnispin: the recorded command sequence W_des of the example. */\n"
        "#ifndef OMNISPIN_GP_EXAMPLE_INPUTS_H\n#define OMNISPIN_GP_EXAMPLE_INPUTS_H\n"
        f"#define OMNISPIN_GP_EXAMPLE_STEPS {sequence.shape[0]}\n"
        "static const double omnispin_gp_example_inputs[OMNISPIN_GP_EXAMPLE_STEPS][6] = "
        + _c_matrix(sequence) + ";\n#endif\n"
    )


_MAKEFILE = """# Build the GP compensator (generated by omnispin, the flags of `omnispin codegen`).
CC = gcc
CFLAGS = """ + " ".join(STRICT_HOST_FLAGS) + """
ARMCC = arm-none-eabi-gcc
ARMFLAGS = $(CFLAGS) -mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard -mthumb \\
	-ffunction-sections -fdata-sections -fstack-usage
ARMLINK = -nostartfiles --specs=nano.specs --specs=nosys.specs -Wl,--gc-sections

example: omnispin_gp.c omnispin_gp_example.c
\t$(CC) $(CFLAGS) -o $@ omnispin_gp.c omnispin_gp_example.c -lm

example-cortex-m7.elf: omnispin_gp.c omnispin_gp_example.c omnispin_startup.c
\t$(ARMCC) $(ARMFLAGS) -DOMNISPIN_SEMIHOSTING -T omnispin_gp_mps2_an500.ld $(ARMLINK) \\
\t\t-o $@ omnispin_gp.c omnispin_gp_example.c omnispin_startup.c -lm

footprint-cortex-m7.elf: omnispin_gp.c omnispin_gp_footprint.c omnispin_startup.c
\t$(ARMCC) $(ARMFLAGS) -T omnispin_gp_budget.ld $(ARMLINK) \\
\t\t-o $@ omnispin_gp.c omnispin_gp_footprint.c omnispin_startup.c -lm

qemu: example-cortex-m7.elf
\tqemu-system-arm -M mps2-an500 -nographic -monitor none -serial none \\
\t\t-semihosting-config enable=on,target=native -kernel example-cortex-m7.elf
"""


def example_sequence(model: GPModel, steps: int = 200, rate_hz: float = 250.0) -> np.ndarray:
    """A smooth recorded command sequence through the model's training inputs.

    Each component oscillates about the training inputs' mean with their standard deviation
    as amplitude and frequencies between 0.3 and 1.3 Hz, sampled at ``rate_hz``: what a
    manoeuvre sends along the training trajectory.

    Returns
    -------
    numpy.ndarray
        ``(steps, 6)`` desired wrenches.

    Examples
    --------
    Every component stays within one standard deviation of the training inputs' mean:

    >>> import numpy as np
    >>> X = np.random.default_rng(0).normal(size=(30, 6))
    >>> model = GPModel.from_data(X, np.full((30, 1), 0.3), output_index=[3],
    ...                           lengthscale=np.full((1, 6), 3.0), signal_variance=[0.01],
    ...                           noise_variance=[1e-4], mean=[0.3])
    >>> sequence = example_sequence(model)  # 200 steps at 250 Hz: 0.8 s
    >>> sequence.shape, example_sequence(model, steps=50).shape
    ((200, 6), (50, 6))
    >>> bool(np.all(np.abs(sequence - X.mean(axis=0)) <= X.std(axis=0) + 1e-12))
    True
    """
    X = np.asarray(model.X)
    centre, spread = X.mean(axis=0), X.std(axis=0)
    t = np.arange(steps)[:, None] / rate_hz
    frequency = np.array([0.5, 0.7, 0.3, 1.1, 0.9, 1.3])
    phase = np.array([0.0, 1.0, 2.0, 0.5, 1.5, 2.5])
    return centre + spread * np.sin(2 * np.pi * frequency * t + phase)


def write_sources(
    model: GPModel,
    directory: str | Path,
    *,
    settings: CompensatorSettings | None = None,
    target: str = "host",
    include_cholesky: bool | None = None,
    sequence: ArrayLike | None = None,
    source: str = "in-memory model",
) -> list[Path]:
    """Write the C package of the compensator for ``model``.

    Parameters
    ----------
    model
        The GP model.
    directory
        Output folder (created).
    settings
        The default settings compiled in (:class:`CompensatorSettings`); ``settings.variance``
        selects the default variance and ``settings.local_points`` sizes the local variance.
    target
        ``"host"`` or ``"cortex-m7"`` (adds start-up, linker scripts and the footprint program).
    include_cholesky
        Whether the exact variance's ``N x N`` Cholesky data are compiled in; default: always
        on the host, on the Cortex-M7 only when ``settings.variance == "exact"`` (for
        ``N = 100`` and three GPs they are 121 KB, above the 64 KB flash budget).
    sequence
        ``(K, 6)`` recorded command sequence of the example (default :func:`example_sequence`).
    source
        Where the model came from, written into the header's comment.

    Returns
    -------
    list of Path
        The files written.

    Examples
    --------
    A one-output GP on 30 points: the host package keeps the Cholesky data, the Cortex-M7 one
    with the default local variance leaves them out and adds the start-up, the footprint
    program and the linker scripts:

    >>> import tempfile
    >>> import numpy as np
    >>> X = np.random.default_rng(0).normal(size=(30, 6))
    >>> model = GPModel.from_data(X, np.full((30, 1), 0.3), output_index=[3],
    ...                           lengthscale=np.full((1, 6), 3.0), signal_variance=[0.01],
    ...                           noise_variance=[1e-4], mean=[0.3])
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     host = [path.name for path in write_sources(model, tmp)]
    ...     config = (Path(tmp) / "omnispin_gp_config.h").read_text().splitlines()
    ...     board = [path.name for path in write_sources(model, Path(tmp) / "m7",
    ...                                                  target="cortex-m7")]
    ...     m7_config = (Path(tmp) / "m7" / "omnispin_gp_config.h").read_text().splitlines()
    >>> sorted(host)
    ['Makefile', 'omnispin_example_output.h', 'omnispin_gp.c', 'omnispin_gp.h',
     'omnispin_gp_config.h', 'omnispin_gp_example.c', 'omnispin_gp_example_inputs.h',
     'omnispin_gp_model.h']
    >>> sorted(set(board) - set(host))
    ['omnispin_gp_budget.ld', 'omnispin_gp_footprint.c', 'omnispin_gp_footprint.ld',
     'omnispin_gp_mps2_an500.ld', 'omnispin_startup.c']
    >>> f'#define OMNISPIN_GP_MODEL_HASH "{model_hash(model)}"' in config
    True
    >>> [line for line in config + m7_config if "N_POINTS" in line or "CHOLESKY" in line]
    ['#define OMNISPIN_GP_N_POINTS 30', '#define OMNISPIN_GP_HAVE_CHOLESKY 1',
     '#define OMNISPIN_GP_N_POINTS 30', '#define OMNISPIN_GP_HAVE_CHOLESKY 0']
    >>> write_sources(model, "unused", settings=CompensatorSettings(variance="exact"),
    ...               include_cholesky=False)
    Traceback (most recent call last):
    ...
    omnispin.toolbox.params.ParameterError: variance: 'exact' needs the Cholesky data ...
    """
    check_target(target)
    settings = settings if settings is not None else CompensatorSettings()
    if include_cholesky is None:
        include_cholesky = target == "host" or settings.variance == "exact"
    if settings.variance == "exact" and not include_cholesky:
        raise ParameterError("variance", "'exact' needs the Cholesky data (include_cholesky)")
    sequence = example_sequence(model) if sequence is None else np.asarray(sequence, float)
    if sequence.ndim != 2 or sequence.shape[1] != 6 or sequence.shape[0] < 1:
        raise ParameterError("sequence", f"must have shape (K, 6) (got {sequence.shape})")
    if not np.all(np.isfinite(sequence)):
        raise ParameterError("sequence", "must be finite")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    files = []
    for name in _FIXED[target]:
        path = directory / name
        path.write_text(c_source(name))
        files.append(path)
    generated = {
        "omnispin_gp_config.h": _config_header(model, settings, include_cholesky, source),
        "omnispin_gp_model.h": _model_header(model, include_cholesky),
        "omnispin_gp_example_inputs.h": _inputs_header(sequence),
        "Makefile": _MAKEFILE,
    }
    if target == "cortex-m7":
        generated["omnispin_gp_mps2_an500.ld"] = mps2_an500_linker_script("4M", "4M", "64K")
        generated["omnispin_gp_footprint.ld"] = mps2_an500_linker_script("4M", "4M", "0")
        generated["omnispin_gp_budget.ld"] = mps2_an500_linker_script(
            f"{BUDGET_FLASH_BYTES // 1024}K", f"{BUDGET_RAM_BYTES // 1024}K", "0"
        )
    for name, text in generated.items():
        path = directory / name
        path.write_text(text)
        files.append(path)
    return files


# -- builds and reports ------------------------------------------------------------------------


@dataclass(frozen=True)
class BuildReport:
    """What a build produced and how big it is.

    ``flash_bytes`` is code plus constant data plus initialised data (text + data), and
    ``static_ram_bytes`` data + bss, of the solver, its model data and the C library
    functions it pulls in (on the Cortex-M7: the footprint program; on the host: the example
    program). ``stack_bytes`` is the worst stack use of one
    ``omnispin_gp_compensate`` call from ``-fstack-usage``/``-fcallgraph-info`` along its call
    graph; calls into the C library (``exp``, ``sqrt``) are listed in ``stack_external``
    (leaf functions whose frames are not in that figure; the qemu run measures the whole
    program's stack by painting it).
    """

    target: str
    compiler: str
    flags: tuple[str, ...]
    example: Path
    footprint: Path | None
    flash_bytes: int
    static_ram_bytes: int
    stack_bytes: int
    stack_external: tuple[str, ...]

    @property
    def ram_bytes(self) -> int:
        """Static RAM plus the worst stack use."""
        return self.static_ram_bytes + self.stack_bytes

    @property
    def fits_budget(self) -> bool:
        """Whether flash and RAM fit the 64 KB / 16 KB embedded budget."""
        return self.flash_bytes <= BUDGET_FLASH_BYTES and self.ram_bytes <= BUDGET_RAM_BYTES

    def as_dict(self) -> dict[str, Any]:
        """JSON-serialisable summary."""
        return {
            "target": self.target,
            "compiler": self.compiler,
            "flags": list(self.flags),
            "example": str(self.example),
            "footprint": str(self.footprint) if self.footprint else None,
            "flash_bytes": self.flash_bytes,
            "static_ram_bytes": self.static_ram_bytes,
            "stack_bytes": self.stack_bytes,
            "stack_external": list(self.stack_external),
            "ram_bytes": self.ram_bytes,
            "budget_flash_bytes": BUDGET_FLASH_BYTES,
            "budget_ram_bytes": BUDGET_RAM_BYTES,
            "fits_budget": self.fits_budget if self.target == "cortex-m7" else None,
        }


def _section_sizes(binary: Path, size_tool: str) -> tuple[int, int]:
    """(text + data, data + bss) of a linked program from binutils' ``size`` (Berkeley)."""
    tool = shutil.which(size_tool)
    if tool is None:
        raise CompileError(f"{size_tool} not found on PATH")
    out = subprocess.run([tool, str(binary)], capture_output=True, text=True, check=True)
    text, data, bss = (int(v) for v in out.stdout.splitlines()[1].split()[:3])
    return text + data, data + bss


_NODE = re.compile(r'node: \{ title: "([^"]+)" label: "[^"]*?\\n[^"]*?\\n(\d+) bytes')
_EDGE = re.compile(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')


def _worst_stack(folder: Path, entry: str) -> tuple[int, tuple[str, ...]]:
    """Worst stack use from ``entry`` along the call graph of the ``.ci`` files in folder."""
    frames: dict[str, int] = {}
    calls: dict[str, set[str]] = {}
    for ci in folder.glob("*.ci"):
        text = ci.read_text()
        for name, size in _NODE.findall(text):
            frames[name] = max(frames.get(name, 0), int(size))
        for source, target in _EDGE.findall(text):
            calls.setdefault(source, set()).add(target)
    if entry not in frames:
        raise CompileError(f"no stack-usage information for {entry} in {folder}")
    reached: set[str] = set()  # called functions without stack information (the C library)

    def depth(name: str, path: tuple[str, ...]) -> int:
        if name in path:  # recursion: the solver has none
            raise CompileError(f"recursive call through {name}: stack use is unbounded")
        if name not in frames:
            reached.add(name)
            return 0
        below = [depth(c, (*path, name)) for c in sorted(calls.get(name, ()))]
        return frames[name] + max(below, default=0)

    worst = depth(entry, ())
    return worst, tuple(sorted(reached))


def build(directory: str | Path, target: str = "host") -> BuildReport:
    """Compile the package written by :func:`write_sources` and measure it.

    The host build is ``gcc`` with :data:`STRICT_HOST_FLAGS` (the example program); the
    Cortex-M7 build is ``arm-none-eabi-gcc`` with :data:`STRICT_CORTEX_M7_FLAGS`, newlib
    (nano), the example linked for the MPS2 AN500 board and the footprint program (the solver
    alone) linked without a stack reservation, whose sizes are compared with the 64 KB / 16 KB
    budget (``make footprint-cortex-m7.elf`` links it within the budget, and fails if it does
    not fit).

    Returns
    -------
    BuildReport
        Paths of the programs (in :func:`omnispin.solvers.codegen.compile_c`'s cache), sizes
        and stack use.
    """
    directory = Path(directory).resolve()
    check_target(target)
    solver = directory / "omnispin_gp.c"
    if target == "host":
        flags = (*STRICT_HOST_FLAGS, *_STACK_FLAGS)
        example = compile_c([solver, directory / "omnispin_gp_example.c"], kind="executable",
                            flags=flags, name="omnispin_gp_example")
        flash, ram = _section_sizes(example, "size")
        stack, external = _worst_stack(example.parent, "omnispin_gp_compensate")
        return BuildReport("host", "gcc", STRICT_HOST_FLAGS, example, None, flash, ram, stack,
                           external)
    startup = directory / "omnispin_startup.c"
    compiler = "arm-none-eabi-gcc"
    board = directory / "omnispin_gp_mps2_an500.ld"
    measure = directory / "omnispin_gp_footprint.ld"
    example = compile_c(
        [solver, directory / "omnispin_gp_example.c", startup],
        kind="executable",
        flags=(*STRICT_CORTEX_M7_FLAGS, "-DOMNISPIN_SEMIHOSTING", "-T", str(board),
               *CORTEX_M7_LINK_FLAGS),
        compiler=compiler,
        inputs=[board],
        name="omnispin_gp_example.elf",
    )
    footprint = compile_c(
        [solver, directory / "omnispin_gp_footprint.c", startup],
        kind="executable",
        flags=(*STRICT_CORTEX_M7_FLAGS, *_STACK_FLAGS, "-T", str(measure),
               *CORTEX_M7_LINK_FLAGS),
        compiler=compiler,
        inputs=[measure],
        name="omnispin_gp_footprint.elf",
    )
    flash, ram = _section_sizes(footprint, "arm-none-eabi-size")
    stack, external = _worst_stack(footprint.parent, "omnispin_gp_compensate")
    return BuildReport("cortex-m7", compiler, STRICT_CORTEX_M7_FLAGS, example, footprint, flash,
                       ram, stack, external)


def parse_example_output(text: str) -> dict[str, Any]:
    r"""Arrays from the example program's output (exact: the doubles are bit patterns).

    Returns
    -------
    dict
        ``status`` and ``iterations`` (K,) ints, ``delta_w`` (K, 6), ``sigma`` and ``beta``
        (K,), ``done`` (the program finished), ``stack_used_bytes`` (qemu runs) or ``None``.

    Examples
    --------
    Two steps as the program prints them (status, iterations, then ``dW``, ``sigma`` and
    ``beta`` as IEEE-754 bit patterns): an accepted step and a rejected input (status -1),
    then the stack high-water mark of a qemu run:

    >>> import struct
    >>> def line(status, iterations, values):
    ...     return " ".join(["s", status, iterations, *(struct.pack(">d", v).hex()
    ...                                                   for v in values)])
    >>> text = "\n".join([line("00000000", "00000001", [0, 0, 0, -0.25, 0, 0, 0.015625, 0.5]),
    ...                   line("ffffffff", "00000000", [0.0] * 8),
    ...                   "done", "stack_used_bytes 00000400"])
    >>> out = parse_example_output(text)
    >>> out["status"].tolist(), out["iterations"].tolist(), out["delta_w"][:, 3].tolist()
    ([0, -1], [1, 0], [-0.25, 0.0])
    >>> out["sigma"].tolist(), out["beta"].tolist(), out["done"], out["stack_used_bytes"]
    ([0.015625, 0.0], [0.5, 0.0], True, 1024)
    """
    out = example_output(text, n_ints=2)
    values = out["doubles"].reshape(out["status"].size, 8)
    return {
        "status": out["status"],
        "iterations": out["ints"][:, 1],
        "delta_w": values[:, :6],
        "sigma": values[:, 6],
        "beta": values[:, 7],
        "done": out["done"],
        "stack_used_bytes": out["stack_used_bytes"],
    }


def run_example(report: BuildReport, timeout_s: float = 600.0) -> dict[str, Any]:
    """Run the example program of a build: natively, or under qemu for the Cortex-M7.

    The Cortex-M7 program runs with ``qemu-system-arm -M mps2-an500 -nographic -monitor none
    -serial none -semihosting-config enable=on,target=native -kernel ELF``.

    Returns
    -------
    dict
        :func:`parse_example_output` of its output, plus ``command`` and ``returncode``.
    """
    text, command, returncode = run_program(report.example, report.target, timeout_s)
    out = parse_example_output(text)
    out["command"] = command
    out["returncode"] = returncode
    return out


# -- Python binding ----------------------------------------------------------------------------


class _CSettings(ctypes.Structure):
    _fields_ = [
        ("filter_gain", ctypes.c_double),
        ("sigmoid_slope", ctypes.c_double),
        ("sigma_threshold", ctypes.c_double),
        ("accept_cost", ctypes.c_double),
        ("gradient_tolerance", ctypes.c_double),
        ("damping", ctypes.c_double),
        ("regularization", ctypes.c_double),
        ("wrench_limit", ctypes.c_double),
        ("wrench_min", ctypes.c_double * 6),
        ("wrench_max", ctypes.c_double * 6),
        ("max_iterations", ctypes.c_int),
        ("use_bounds", ctypes.c_int),
        ("variance_mode", ctypes.c_int),
        ("local_points", ctypes.c_int),
    ]


class _CState(ctypes.Structure):
    _fields_ = [("delta_w", ctypes.c_double * 6)]


class _CInfo(ctypes.Structure):
    _fields_ = [
        ("status", ctypes.c_int),
        ("iterations", ctypes.c_int),
        ("cost", ctypes.c_double),
        ("sigma", ctypes.c_double),
        ("beta", ctypes.c_double),
        ("delta_w_star", ctypes.c_double * 6),
    ]


def _c_settings(settings: CompensatorSettings) -> _CSettings:
    s = _CSettings()
    for name in ("filter_gain", "sigmoid_slope", "sigma_threshold", "accept_cost",
                 "gradient_tolerance", "damping", "regularization", "wrench_limit"):
        setattr(s, name, float(getattr(settings, name)))
    if settings.use_bounds:
        s.wrench_min[:] = list(settings.wrench_min)
        s.wrench_max[:] = list(settings.wrench_max)
    s.max_iterations = settings.max_iterations
    s.use_bounds = int(settings.use_bounds)
    s.variance_mode = _VARIANCE_MODE[settings.variance]
    s.local_points = settings.local_points
    return s


class CompiledCompensation:
    """The generated C compensator compiled for this host and loaded with ctypes.

    Build one with :meth:`build`; the library is cached by content
    (:func:`omnispin.solvers.codegen.compile_c`), so a second build of the same model and
    settings only loads it. The settings passed to :meth:`step` and :meth:`run` are converted
    to the C ``omnispin_gp_settings`` struct on every call.

    Examples
    --------
    >>> import numpy as np
    >>> X = np.random.default_rng(0).normal(size=(30, 6))
    >>> model = GPModel.from_data(X, np.full((30, 1), 0.3), output_index=[3],
    ...                           lengthscale=np.full((1, 6), 3.0), signal_variance=[0.01],
    ...                           noise_variance=[1e-4], mean=[0.3])
    >>> compiled = CompiledCompensation.build(model)
    >>> step = compiled.step(CompensatorSettings(), np.zeros(6), np.zeros(6))
    >>> step.status, round(float(step.delta_w_star[3]), 6)
    ('accepted', -0.3)
    """

    def __init__(self, library: str | Path, model: GPModel) -> None:
        self.library_path = Path(library)
        self.model = model
        lib = ctypes.CDLL(str(self.library_path))
        lib.omnispin_gp_compensate.restype = ctypes.c_int
        lib.omnispin_gp_compensate.argtypes = [
            ctypes.POINTER(_CSettings), ctypes.POINTER(_CState), DOUBLE_P, DOUBLE_P,
            ctypes.POINTER(_CInfo),
        ]
        lib.omnispin_gp_run.restype = None
        lib.omnispin_gp_run.argtypes = [
            ctypes.POINTER(_CSettings), ctypes.POINTER(_CState), DOUBLE_P, ctypes.c_int,
            DOUBLE_P, INT_P, INT_P, DOUBLE_P, DOUBLE_P,
        ]
        lib.omnispin_gp_default_settings.argtypes = [ctypes.POINTER(_CSettings)]
        lib.omnispin_gp_check_settings.argtypes = [ctypes.POINTER(_CSettings)]
        lib.omnispin_gp_mean_jacobian.restype = ctypes.c_int
        lib.omnispin_gp_mean_jacobian.argtypes = [DOUBLE_P, DOUBLE_P, DOUBLE_P]
        lib.omnispin_gp_variance.restype = ctypes.c_int
        lib.omnispin_gp_variance.argtypes = [DOUBLE_P, ctypes.c_int, ctypes.c_int, DOUBLE_P]
        lib.omnispin_gp_time_sequence.argtypes = [
            ctypes.POINTER(_CSettings), ctypes.POINTER(_CState), DOUBLE_P, ctypes.c_int,
            DOUBLE_P, INT_P,
        ]
        self._lib = lib

    @classmethod
    def build(
        cls,
        model: GPModel,
        settings: CompensatorSettings | None = None,
        *,
        include_cholesky: bool = True,
        flags: tuple[str, ...] = STRICT_HOST_FLAGS,
    ) -> CompiledCompensation:
        """Generate the C for ``model`` (:func:`write_sources`), compile it and load it."""
        settings = settings if settings is not None else CompensatorSettings()
        with tempfile.TemporaryDirectory(prefix="omnispin-gp-") as tmp:
            folder = Path(tmp)
            write_sources(model, folder, settings=settings, include_cholesky=include_cholesky,
                          sequence=np.zeros((1, 6)))
            extra = ("omnispin_gp_bench.c", "omnispin_gp_casadi.c")
            for name in extra:
                (folder / name).write_text(c_source(name))
            library = compile_c([folder / "omnispin_gp.c", *(folder / name for name in extra)],
                                kind="shared", flags=flags, name="libomnispin_gp.so")
        return cls(library, model)

    def casadi_function(self) -> ca.Function:
        """``omnispin_gp_step(wrench_des, state, params) -> (wrench_cmd, state_next)``.

        The compiled solver as a CasADi external Function (``params``: the filter constants of
        :data:`omnispin.solvers.compensation.FILTER_PARAMETERS`; the other settings are those
        the library was built with). No derivatives.
        """
        return ca.external("omnispin_gp_step", str(self.library_path))

    def default_settings_struct(self) -> _CSettings:
        """The C default settings (``omnispin_gp_default_settings``)."""
        s = _CSettings()
        self._lib.omnispin_gp_default_settings(ctypes.byref(s))
        return s

    def check_settings(self, settings: CompensatorSettings) -> bool:
        """Whether the C code accepts these settings."""
        return self._lib.omnispin_gp_check_settings(ctypes.byref(_c_settings(settings))) == 0

    def step(
        self, settings: CompensatorSettings, delta_w_prev: ArrayLike, wrench_des: ArrayLike
    ) -> CompensationStep:
        """One call of ``omnispin_gp_compensate``.

        As :func:`~omnispin.solvers.compensation.compensation_step` does it in CasADi.
        """
        state = _CState()
        state.delta_w[:] = [float(v) for v in np.asarray(delta_w_prev, float).reshape(6)]
        wrench = np.ascontiguousarray(np.asarray(wrench_des, float).reshape(6))
        delta_w = np.zeros(6)
        info = _CInfo()
        code = self._lib.omnispin_gp_compensate(
            ctypes.byref(_c_settings(settings)), ctypes.byref(state), pointer(wrench),
            pointer(delta_w), ctypes.byref(info),
        )
        return CompensationStep(
            delta_w=delta_w,
            delta_w_star=np.array(info.delta_w_star[:]),
            status=STATUS_CODES[code],
            iterations=int(info.iterations),
            cost=float(info.cost),
            sigma=float(info.sigma),
            beta=float(info.beta),
        )

    def run(
        self,
        settings: CompensatorSettings,
        wrench_des: ArrayLike,
        delta_w_prev: ArrayLike | None = None,
    ) -> dict[str, np.ndarray]:
        """``omnispin_gp_run`` along a sequence ``(K, 6)`` from a state (default zero).

        Returns
        -------
        dict
            ``delta_w`` (K, 6), ``status`` and ``iterations`` (K,) ints, ``sigma``, ``beta``.
        """
        wrench = np.ascontiguousarray(np.asarray(wrench_des, float).reshape(-1, 6))
        k = wrench.shape[0]
        state = _CState()
        if delta_w_prev is not None:
            state.delta_w[:] = [float(v) for v in np.asarray(delta_w_prev, float).reshape(6)]
        out = {
            "delta_w": np.zeros((k, 6)),
            "status": np.zeros(k, dtype=np.intc),
            "iterations": np.zeros(k, dtype=np.intc),
            "sigma": np.zeros(k),
            "beta": np.zeros(k),
        }
        self._lib.omnispin_gp_run(
            ctypes.byref(_c_settings(settings)), ctypes.byref(state), pointer(wrench), k,
            pointer(out["delta_w"]), pointer(out["status"], INT_P),
            pointer(out["iterations"], INT_P), pointer(out["sigma"]), pointer(out["beta"]),
        )
        return out

    def time_sequence(
        self, settings: CompensatorSettings, wrench_des: ArrayLike
    ) -> tuple[np.ndarray, np.ndarray]:
        """Seconds and iterations of every call along a sequence, timed inside C."""
        wrench = np.ascontiguousarray(np.asarray(wrench_des, float).reshape(-1, 6))
        k = wrench.shape[0]
        seconds = np.zeros(k)
        iterations = np.zeros(k, dtype=np.intc)
        self._lib.omnispin_gp_time_sequence(
            ctypes.byref(_c_settings(settings)), ctypes.byref(_CState()), pointer(wrench), k,
            pointer(seconds), pointer(iterations, INT_P),
        )
        return seconds, iterations

    def mean_jacobian(self, xi: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean (n_out,) and Jacobian (n_out, 6) from the C code.

        Raises
        ------
        ParameterError
            ``xi`` is not finite (the C code's status is the message).
        """
        x = np.ascontiguousarray(np.asarray(xi, float).reshape(6))
        mean = np.zeros(self.model.n_outputs)
        jac = np.zeros((self.model.n_outputs, 6))
        code = self._lib.omnispin_gp_mean_jacobian(pointer(x), pointer(mean), pointer(jac))
        if code != 0:
            raise ParameterError("xi", f"rejected by the C code ({STATUS_CODES[code]})")
        return mean, jac

    def variance(self, xi: ArrayLike, variance: str = "exact", local_points: int = 16
                 ) -> np.ndarray:
        """Posterior variance (n_out,) from the C code (exact or local).

        Raises
        ------
        ParameterError
            ``xi`` is not finite, or ``variance``/``local_points`` is rejected (the C code's
            status is the message).
        """
        x = np.ascontiguousarray(np.asarray(xi, float).reshape(6))
        out = np.zeros(self.model.n_outputs)
        code = self._lib.omnispin_gp_variance(pointer(x), _VARIANCE_MODE[variance],
                                              int(local_points), pointer(out))
        if code != 0:
            field = "xi" if STATUS_CODES[code] == "nonfinite_input" else "variance"
            raise ParameterError(field, f"rejected by the C code ({STATUS_CODES[code]})")
        return out


# -- fuzzing -----------------------------------------------------------------------------------

_FUZZ_FIELDS = ("cases", "violations", "max_iterations", "numerical_failure",
                "invalid_settings", "out_of_range", "nonfinite_input", "accepted",
                "best_effort", "zero")


def fuzz(
    model: GPModel,
    cases: int = 10_000,
    *,
    seed: int = 1,
    settings: CompensatorSettings | None = None,
    include_cholesky: bool = True,
    timeout_s: float = 3600.0,
) -> dict[str, Any]:
    """Fuzz the generated C solver built with AddressSanitizer and UBSan.

    Random inputs near and far from the training data, huge values, NaN, +-Inf, 1e30,
    +-DBL_MAX and denormals in the wrench and the state, random valid and some invalid
    settings (``omnispin_gp_fuzz.c``). The program aborts on any sanitizer finding.

    Returns
    -------
    dict
        ``cases``, ``violations`` (broken invariants; 0 expected), ``max_iterations`` (the
        largest iteration count seen), counts per status, ``returncode``, ``sanitizer``
        (the sanitizer's report, empty when clean) and ``command``.
    """
    settings = settings if settings is not None else CompensatorSettings()
    with tempfile.TemporaryDirectory(prefix="omnispin-gp-fuzz-") as tmp:
        folder = Path(tmp)
        write_sources(model, folder, settings=settings, include_cholesky=include_cholesky,
                      sequence=np.zeros((1, 6)))
        (folder / "omnispin_gp_fuzz.c").write_text(c_source("omnispin_gp_fuzz.c"))
        (folder / "omnispin_gp_fuzz_points.h").write_text(
            "/* Training inputs and modelled components, for drawing inputs near the data. */\n"
            "#ifndef OMNISPIN_GP_FUZZ_POINTS_H\n#define OMNISPIN_GP_FUZZ_POINTS_H\n"
            "static const double omnispin_gp_fuzz_X[OMNISPIN_GP_N_POINTS][6] = "
            + _c_matrix(model.X) + ";\n"
            "static const int omnispin_gp_fuzz_outputs[OMNISPIN_GP_N_OUTPUTS] = {"
            + ", ".join(str(int(i)) for i in model.output_index) + "};\n"
            "#endif /* OMNISPIN_GP_FUZZ_POINTS_H */\n"
        )
        program = compile_c(
            [folder / "omnispin_gp.c", folder / "omnispin_gp_fuzz.c"],
            kind="executable",
            flags=(*WARNING_FLAGS, *STRICT_WARNING_FLAGS, *_SANITIZE_FLAGS),
            name="omnispin_gp_fuzz",
        )
    command = [str(program), str(int(cases)), str(int(seed))]
    result = subprocess.run(command, capture_output=True, text=True, timeout=timeout_s,
                            check=False)
    out: dict[str, Any] = {"returncode": result.returncode, "command": " ".join(command),
                           "sanitizer": result.stderr.strip()}
    tokens = result.stdout.split()
    for key in _FUZZ_FIELDS:
        if key in tokens:
            out[key] = int(tokens[tokens.index(key) + 1])
    return out
