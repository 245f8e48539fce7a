r"""C code for a discrete controller: what runs on the DSP.

:func:`export_c` writes a C99 header and source with no dynamic memory and this interface
(``PREFIX`` the upper-case name):

.. code-block:: c

    typedef struct { double x[PREFIX_NX_STORAGE]; } name_state;    /* float for "float" */
    void name_init(name_state *s);                                 /* zero state */
    void name_step(name_state *s, const double *y, double *u);
    #define PREFIX_NY …   #define PREFIX_NU …   #define PREFIX_NX …   #define PREFIX_DT …

One call of ``name_step`` is one sample of the controller
:math:`u_k = \operatorname{sat}(C x_k + D y_k)`, then :math:`x_{k+1} = A x_k + B y_k`,
with :math:`\operatorname{sat}` the clip to :math:`\pm v_{max}` (the update reads ``y``
only, as the simulator's controller does).

**Realisation, chosen for round-off.** The controller is written in real modal
(block-diagonal) coordinates :math:`z = V^{-1}x`: a 1×1 block :math:`\lambda` per real
pole and a 2×2 block :math:`\begin{bmatrix} a & b \\ -b & a\end{bmatrix}` per pair
:math:`a \pm jb`, each block scaled so that its rows of :math:`B` and columns of
:math:`C` have equal norms. Each pole is then set by its own two coefficients (no
polynomial coefficients whose rounding moves lightly damped poles, as in companion
forms), every block is a normal matrix (:math:`\|A_i\| = |\lambda_i|`, so rounding
errors are not amplified transiently as in a non-normal dense realisation), and the step
costs :math:`O(n)` operations for the dynamics instead of :math:`O(n^2)`. When the
eigenvector basis is ill conditioned (:math:`\kappa(V) >` :data:`MODAL_CONDITION_LIMIT`,
e.g. a defective :math:`A`) the dense realisation is kept, balanced by a diagonal
similarity (powers of two). The coefficients are printed with 17 significant digits
(``double``, exact binary64 round trip) or 9 (``float``).

A small test driver (``name_driver.c``, ``main`` reading ``PREFIX_NY`` numbers per line from
standard input and printing ``PREFIX_NU`` per line) is written beside them.
"""

from __future__ import annotations

import keyword
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._riccati import balancing_scaling
from .controller import Controller, as_controller
from .errors import InputError
from .output import write_text_atomic

#: Largest condition number of the (column-normalised) eigenvector basis for the modal form.
MODAL_CONDITION_LIMIT = 1e6
_PRECISIONS = {"double": ("double", 17, ""), "float": ("float", 9, "f")}
_C_KEYWORDS = set(
    "auto break case char const continue default do double else enum extern float for goto if inline int "
    "long register restrict return short signed sizeof static struct switch typedef union unsigned void "
    "volatile while _Bool _Complex _Imaginary".split()
)


@dataclass(frozen=True, eq=False)
class Realisation:
    """A controller realisation laid out for code: real blocks of ``A`` and dense ``B, C, D``.

    Attributes
    ----------
    blocks : list of (int, int)
        ``(first state, size)`` of each diagonal block of ``A`` (sizes 1 and 2 in modal
        form; one block of size ``n`` in dense form).
    A, B, C, D : ndarray
        The realisation (``A`` block diagonal in modal form).
    form : str
        ``"modal"`` or ``"dense"``.
    """

    blocks: list
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    form: str


def realisation(controller: Controller) -> Realisation:
    """The realisation :func:`export_c` writes (see the module notes)."""
    K = controller
    n = K.order
    if n == 0:
        return Realisation([], K.A, K.B, K.C, K.D, "modal")
    modal = _modal(K)
    if modal is not None:
        return modal
    t = balancing_scaling(K.A)
    A = K.A * t[None, :] / t[:, None]
    return Realisation([(0, n)], A, K.B / t[:, None], K.C * t[None, :], K.D.copy(), "dense")


def _modal(K: Controller) -> Realisation | None:
    lam, V = np.linalg.eig(K.A)
    V = V / np.linalg.norm(V, axis=0)
    if not np.all(np.isfinite(V)) or np.linalg.cond(V) > MODAL_CONDITION_LIMIT:
        return None
    n = K.order
    # real basis: v (real λ), [Re v, Im v] (pair a ± jb, the one with b > 0)
    columns: list[np.ndarray] = []
    blocks: list[tuple[int, int]] = []
    seen = np.zeros(n, dtype=bool)
    for i in np.argsort(-np.abs(lam), kind="stable"):
        if seen[i]:
            continue
        seen[i] = True
        if lam[i].imag == 0:
            blocks.append((len(columns), 1))
            columns.append(V[:, i].real)
            continue
        j = int(np.argmin(np.where(seen, np.inf, np.abs(lam - np.conj(lam[i])))))
        seen[j] = True
        v = V[:, i] if lam[i].imag > 0 else V[:, j]
        blocks.append((len(columns), 2))
        columns += [v.real, v.imag]
    W = np.array(columns).T
    if np.linalg.cond(W) > MODAL_CONDITION_LIMIT:
        return None
    A = np.linalg.solve(W, K.A @ W)
    B = np.linalg.solve(W, K.B)
    C = K.C @ W
    for start, size in blocks:  # equal row norms of B and column norms of C per block
        rows = np.arange(start, start + size)
        b, c = np.linalg.norm(B[rows]), np.linalg.norm(C[:, rows])
        if b > 0 and c > 0:
            s = np.sqrt(b / c)
            B[rows] /= s
            C[:, rows] *= s
        mask = np.ones(n, dtype=bool)
        mask[rows] = False
        A[np.ix_(rows, mask)] = 0.0  # exactly block diagonal (off-block entries are rounding)
        A[np.ix_(mask, rows)] = 0.0
        if size == 2:  # the exact rotation-scaling form [[a, b], [-b, a]]
            a = 0.5 * (A[start, start] + A[start + 1, start + 1])
            bb = 0.5 * (A[start, start + 1] - A[start + 1, start])
            A[start : start + 2, start : start + 2] = [[a, bb], [-bb, a]]
    return Realisation(blocks, A, B, C, K.D.copy(), "modal")


def export_c(
    controller,
    name: str = "beam_ctrl",
    folder=".",
    precision: str = "double",
    v_max=500.0,
    driver: bool = True,
) -> tuple[Path, Path]:
    r"""Write ``folder/name.h`` and ``folder/name.c`` for a discrete controller.

    Parameters
    ----------
    controller : Controller
        Discrete-time (``dt > 0``, e.g. from :func:`smartbeam_rs.discretize`).
    name : str
        C identifier prefix of the type, the functions and (upper-cased) the macros.
    folder : path-like
        Existing folder to write into.
    precision : {"double", "float"}
        Scalar type of the state, the coefficients and the interface.
    v_max : float, array_like or None
        Saturation limit(s) of the outputs (V); ``None`` for none.
    driver : bool
        Also write ``folder/name_driver.c`` (a ``main`` for testing: one line of ``NY``
        measurements in, one line of ``NU`` outputs out).

    Returns
    -------
    (Path, Path)
        The header and the source.

    Raises
    ------
    InputError
        A continuous controller, a name that is not a C identifier, an unknown precision,
        bad limits, or a folder that does not exist.

    Examples
    --------
    >>> import tempfile, smartbeam_rs as sb
    >>> K = sb.discretize(sb.Controller([[-100.0]], [[100.0]], [[1.0]], [[0.0]]), fs=1000.0)
    >>> header, source = sb.export_c(K, name="lowpass", folder=tempfile.mkdtemp())
    >>> header.name, source.name
    ('lowpass.h', 'lowpass.c')
    """
    K = as_controller(controller)
    if not K.dt:
        raise InputError("controller: must be discrete-time (dt > 0); use sb.discretize first")
    if (
        not isinstance(name, str)
        or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name)
        or (name in _C_KEYWORDS or keyword.iskeyword(name))
    ):
        raise InputError(f"name: must be a C identifier, got {name!r}")
    if precision not in _PRECISIONS:
        raise InputError(f"precision: must be 'double' or 'float', got {precision!r}")
    directory = Path(folder)
    if not directory.is_dir():
        raise InputError(f"folder: {directory} is not an existing folder")
    limits = _limits(v_max, K.nu)
    r = realisation(K)
    header = directory / f"{name}.h"
    source = directory / f"{name}.c"
    write_text_atomic(header, _header(name, K, precision))
    write_text_atomic(source, _source(name, r, limits, precision, K))
    if driver:
        write_text_atomic(directory / f"{name}_driver.c", _driver(name, precision))
    return header, source


def _limits(v_max, nu: int) -> np.ndarray | None:
    if v_max is None:
        return None
    try:
        values = np.broadcast_to(np.asarray(v_max, dtype=float), (nu,)).copy()
    except (TypeError, ValueError):
        raise InputError(f"v_max: expected a scalar or {nu} limits, got {v_max!r}") from None
    if np.any(np.isnan(values)) or np.any(values <= 0):
        raise InputError(f"v_max: limits must be > 0 (inf for none), got {values}")
    return values


def _number(value: float, digits: int, suffix: str) -> str:
    if not np.isfinite(value):
        return "HUGE_VAL" if suffix == "" else "HUGE_VALF"
    text = f"{value:.{digits}g}"
    if suffix and not any(ch in text for ch in ".e"):
        text += ".0"
    return text + suffix


def _header(name: str, K: Controller, precision: str) -> str:
    scalar = _PRECISIONS[precision][0]
    macro = name.upper()
    return f"""/* {name}.h — discrete-time controller exported by smartbeam_rs ({K.name}).
 * One call of {name}_step is one sample: u = sat(C x + D y), then x <- A x + B y.
 * C99, no dynamic memory. Sample time {macro}_DT seconds. */
#ifndef {macro}_H
#define {macro}_H

#define {macro}_NY {K.ny}
#define {macro}_NU {K.nu}
#define {macro}_NX {K.order}
#define {macro}_DT {K.dt!r}

typedef struct {{
    {scalar} x[{max(K.order, 1)}];
}} {name}_state;

void {name}_init({name}_state *s);
void {name}_step({name}_state *s, const {scalar} *y, {scalar} *u);

#endif /* {macro}_H */
"""


def _source(name: str, r: Realisation, limits, precision: str, K: Controller) -> str:
    scalar, digits, suffix = _PRECISIONS[precision]
    num = lambda v: _number(float(v), digits, suffix)  # noqa: E731
    n, ny, nu = r.A.shape[0], r.D.shape[1], r.D.shape[0]
    lines = [
        f'/* {name}.c — {r.form} realisation of "{K.name}" (see {name}.h). */',
        f'#include "{name}.h"',
        "#include <math.h>",
        "",
    ]
    if n:
        lines += [
            f"static const {scalar} B[{n}][{ny}] = {_array(r.B, num)};",
            f"static const {scalar} C[{nu}][{n}] = {_array(r.C, num)};",
        ]
    lines.append(f"static const {scalar} D[{nu}][{ny}] = {_array(r.D, num)};")
    if limits is not None:
        lines.append(f"static const {scalar} V_MAX[{nu}] = {{{', '.join(num(v) for v in limits)}}};")
    if r.form == "dense":
        lines.append(f"static const {scalar} A[{n}][{n}] = {_array(r.A, num)};")
    lines += ["", f"void {name}_init({name}_state *s)", "{"]
    lines.append(f"    for (int i = 0; i < {n}; ++i) s->x[i] = 0;" if n else "    s->x[0] = 0;")
    lines += ["}", "", f"void {name}_step({name}_state *s, const {scalar} *y, {scalar} *u)", "{"]
    if n:
        lines += [f"    {scalar} x[{n}];", f"    for (int i = 0; i < {n}; ++i) x[i] = s->x[i];"]
    else:
        lines.append("    (void)s;")
    lines += [f"    for (int i = 0; i < {nu}; ++i) {{", f"        {scalar} v = 0;"]
    if n:
        lines.append(f"        for (int j = 0; j < {n}; ++j) v += C[i][j] * x[j];")
    lines.append(f"        for (int j = 0; j < {ny}; ++j) v += D[i][j] * y[j];")
    if limits is not None:
        lines += [
            "        if (v > V_MAX[i]) v = V_MAX[i];",
            "        if (v < -V_MAX[i]) v = -V_MAX[i];",
        ]
    lines += ["        u[i] = v;", "    }"]
    if r.form == "dense":
        lines += [
            f"    for (int i = 0; i < {n}; ++i) {{",
            f"        {scalar} v = 0;",
            f"        for (int j = 0; j < {n}; ++j) v += A[i][j] * x[j];",
            f"        for (int j = 0; j < {ny}; ++j) v += B[i][j] * y[j];",
            "        s->x[i] = v;",
            "    }",
        ]
    elif n:
        for start, size in r.blocks:
            i = start
            if size == 1:
                lines.append(f"    s->x[{i}] = {num(r.A[i, i])} * x[{i}];")
            else:
                a, b = r.A[i, i], r.A[i, i + 1]
                lines.append(f"    s->x[{i}] = {num(a)} * x[{i}] + {num(b)} * x[{i + 1}];")
                lines.append(f"    s->x[{i + 1}] = {num(-b)} * x[{i}] + {num(a)} * x[{i + 1}];")
        lines += [
            f"    for (int i = 0; i < {n}; ++i)",
            f"        for (int j = 0; j < {ny}; ++j) s->x[i] += B[i][j] * y[j];",
        ]
    lines += ["}", ""]
    return "\n".join(lines)


def _array(M: np.ndarray, num) -> str:
    body = ",\n    ".join("{" + ", ".join(num(v) for v in row) + "}" for row in M)
    return "{\n    " + body + "\n}"


def _driver(name: str, precision: str) -> str:
    scalar = _PRECISIONS[precision][0]
    macro = name.upper()
    read = "%f" if precision == "float" else "%lf"
    return f"""/* {name}_driver.c — test driver: {macro}_NY measurements per line in,
 * {macro}_NU outputs per line out. */
#include <stdio.h>
#include "{name}.h"

int main(void)
{{
    {name}_state s;
    {scalar} y[{macro}_NY > 0 ? {macro}_NY : 1], u[{macro}_NU];
    {name}_init(&s);
    for (;;) {{
        for (int j = 0; j < {macro}_NY; ++j)
            if (scanf("{read}", &y[j]) != 1) return 0;
        {name}_step(&s, y, u);
        for (int i = 0; i < {macro}_NU; ++i)
            printf(i + 1 < {macro}_NU ? "%.17g " : "%.17g\\n", (double)u[i]);
    }}
}}
"""
