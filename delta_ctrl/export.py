"""C export of the control laws (10)-(14): the expression the simulator uses, as C for a 1 kHz loop.

The paper ran its controllers "in C language at a sampling time of 1 ms" (section 4). This
module generates that C from the one CasADi expression of each law,
:func:`delta_ctrl.controllers.control_torque` (the function the simulator's compiled step
calls), with CasADi's code generator, and wraps it in one documented step function::

    int delta_ctrl_step(const double q[3], const double q_d[3], const double qd_d[3],
                        const double v[3], const double p[13], double tau[3]);

with q the measured joint angles, q_d and qd_d the reference, v the velocity estimate
(the simulator's: the filtered difference of the encoder), p the gains and phi in
:data:`~delta_ctrl.controllers.PARAMETER_NAMES` order, and tau the joint torques of
NPD, PD-SMC or NPD-SMC (``q~ = q_d - q``, ``q~dot = qd_d - v``). With ``bake_gains`` the
gains are compiled in as constants and ``p`` is not an argument.

The generated code allocates nothing (the step's work arrays are on its stack, of sizes
fixed at generation), reads only constant static data (sparsity patterns) and writes no
global. CasADi's entry points of the same function (``delta_ctrl_law_casadi``,
``..._work``, ``..._checkout``) stay in the file for users of CasADi's C API. Parameters
that CasADi's generic signatures do not use are cast to void, so the file compiles with
``gcc -O2 -Wall -Wextra -Werror -std=c99``.
"""

from __future__ import annotations

import re
import textwrap
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from .controllers import PARAMETER_NAMES, ControllerSpec, control_torque, parameter_vector, tracking_errors
from .errors import ConfigError
from .fileio import atomic_directory, MARKER
from .gains import Gains

__all__ = ["ExportedLaw", "step_function", "generate_c", "export_c", "C_FLAGS", "SOURCE", "HEADER"]

#: The flags the export is checked against (tests and README).
C_FLAGS: tuple[str, ...] = ("-O2", "-Wall", "-Wextra", "-Werror", "-std=c99")
#: File names of the export.
SOURCE, HEADER, README, EXAMPLE = "delta_ctrl_law.c", "delta_ctrl_law.h", "README.md", "example.c"
_CASADI_NAME = "delta_ctrl_law_casadi"
_INPUTS = ("q", "q_d", "qd_d", "v")


def step_function(spec: ControllerSpec, gains: Gains | None = None, n: int = 3) -> ca.Function:
    """``tau = f(q, q_d, qd_d, v[, p])``: the law of ``spec`` on measurements, as a CasADi Function.

    Parameters
    ----------
    spec : ControllerSpec
        Law, switching function and boundary layer phi.
    gains : Gains, optional
        Bake these gains (and ``spec.boundary_layer``) in as constants; when None, the
        parameter vector p is the last input.
    n : int
        Number of joints.

    Returns
    -------
    casadi.Function
        Named ``delta_ctrl_law_casadi``; inputs as above, output ``tau``.
    """
    q, q_d, qd_d, v = (ca.SX.sym(name, n) for name in _INPUTS)
    e, ed = tracking_errors(q_d, q, qd_d, v)
    if gains is None:
        p = ca.SX.sym("p", len(PARAMETER_NAMES))
        tau = control_torque(spec, e, ed, p)
        return ca.Function(_CASADI_NAME, [q, q_d, qd_d, v, p], [tau], [*_INPUTS, "p"], ["tau"])
    tau = control_torque(spec, e, ed, ca.DM(parameter_vector(gains, spec.boundary_layer)))
    return ca.Function(_CASADI_NAME, [q, q_d, qd_d, v], [tau], list(_INPUTS), ["tau"])


_DEFINITION = re.compile(r"^(?:static |CASADI_SYMBOL_EXPORT )?[A-Za-z_][\w \*]*?\b\w+\(([^()]*)\)\s*\{\s*$")


def _void_unused(source: str) -> str:
    """Cast every parameter of every multi-line function definition to void (silences -Wextra)."""
    out = []
    for line in source.splitlines():
        out.append(line)
        m = _DEFINITION.match(line)
        if m and m.group(1).strip() not in ("", "void"):
            names = [re.findall(r"\w+", p)[-1] for p in m.group(1).split(",")]
            out.append("  " + " ".join(f"(void){name};" for name in names))
    return "\n".join(out) + "\n"


@dataclass(frozen=True)
class ExportedLaw:
    """The generated files' text, and what they were generated from."""

    spec: ControllerSpec
    baked: Gains | None
    source: str
    header: str
    readme: str
    example: str

    @property
    def files(self) -> dict[str, str]:
        """File name to content."""
        return {SOURCE: self.source, HEADER: self.header, README: self.readme, EXAMPLE: self.example}


def generate_c(spec: ControllerSpec, gains: Gains | None = None, *, bake_gains: bool = False,
               gains_source: str = "the paper's gains") -> ExportedLaw:
    """Generate the C source, header, README and example of one law.

    Parameters
    ----------
    spec : ControllerSpec
        Law, switching function and phi.
    gains : Gains, optional
        The gains to bake in (with ``bake_gains``) and to use in the example (default
        the paper's).
    bake_gains : bool
        Compile the gains in as constants instead of taking p as an argument.
    gains_source : str
        Where the gains came from (written in the files).

    Returns
    -------
    ExportedLaw
        The generated texts (C source, header, example, README), not yet written anywhere.
    """
    gains = gains if gains is not None else Gains.paper()
    f = step_function(spec, gains if bake_gains else None)
    gen = ca.CodeGenerator(SOURCE, {"with_header": False})
    gen.add(f)
    generated = _void_unused(gen.dump())
    sizes = dict(arg=f.sz_arg(), res=f.sz_res(), iw=max(f.sz_iw(), 1), w=max(f.sz_w(), 1))
    law = f"{spec.title} ({spec.law}" + (f", switch {spec.switch}, phi = {spec.boundary_layer:g} rad/s)"
                                        if spec.law != "npd" else ")")
    p_arg = "" if bake_gains else ", const double p[13]"
    p_doc = ("the gains are compiled in (" + gains_source + ")" if bake_gains else
             "p: the gains and phi, in this order: " + ", ".join(PARAMETER_NAMES))
    header = _HEADER.format(law=law, p_arg=p_arg, p_doc=p_doc, flags=" ".join(C_FLAGS))
    args = "  arg[0] = q; arg[1] = q_d; arg[2] = qd_d; arg[3] = v;" + ("" if bake_gains else " arg[4] = p;")
    first_free = 4 if bake_gains else 5
    clear = "".join(f"  arg[{k}] = 0;\n" for k in range(first_free, sizes["arg"]))
    clear += "".join(f"  res[{k}] = 0;\n" for k in range(1, sizes["res"]))
    step = _STEP.format(p_arg=p_arg, args=args, clear=clear, name=_CASADI_NAME, **sizes)
    source = (f"/* {law}: generated by delta_ctrl from controllers.control_torque (one expression for the\n"
              f"   simulator and this file). The step function is at the end; see {HEADER}. */\n"
              f"#include \"{HEADER}\"\n\n" + generated + step)
    p_values = parameter_vector(gains, spec.boundary_layer)
    example = _EXAMPLE.format(
        p_decl="" if bake_gains else "  const double p[13] = {" + ", ".join(repr(float(v)) for v in p_values) + "};\n",
        p_call="" if bake_gains else ", p")
    readme = _README.format(law=law, p_call="" if bake_gains else ", p", p_doc=p_doc, flags=" ".join(C_FLAGS),
                            baked="baked in (" + gains_source + ")" if bake_gains else "an input, p",
                            table="\n".join(f"| {k} | `{name}` | {v:g} |" for k, (name, v) in
                                            enumerate(zip(PARAMETER_NAMES, p_values))))
    return ExportedLaw(spec, gains if bake_gains else None, source, header, readme, example)


def export_c(out: str | Path, spec: ControllerSpec, gains: Gains | None = None, *, bake_gains: bool = False,
             gains_source: str = "the paper's gains") -> Path:
    """Write the export of :func:`generate_c` into directory ``out``, atomically.

    Parameters
    ----------
    out : str | Path
        Directory to write (created, or replaced when it holds a previous export).
    spec : ControllerSpec
        The law and its switching function.
    gains : Gains, optional
        Gains baked in (with ``bake_gains``) and used by the example; default the paper's.
    bake_gains : bool, optional
        Compile the gains in as constants instead of taking the parameter vector p.
    gains_source : str, optional
        Where the gains came from, quoted in the README and the header.

    Returns
    -------
    Path
        The directory.

    Raises
    ------
    ConfigError
        If ``out`` cannot be written (parent missing or not writable, or a file).
    """
    law = generate_c(spec, gains, bake_gains=bake_gains, gains_source=gains_source)

    def fill(tmp: Path) -> None:
        for name, text in law.files.items():
            (tmp / name).write_text(text)

    target = Path(out)
    if target.exists() and target.is_dir() and any(p.name not in law.files and p.name != MARKER
                                                   for p in target.iterdir()):
        raise ConfigError(f"--out {target}: exists and holds other files; give a new or an export directory")
    return atomic_directory(target, fill)


_HEADER = textwrap.dedent("""\
    /* delta_ctrl_law.h: one step of the control law {law}, generated by delta_ctrl.
     *
     *   int delta_ctrl_step(const double q[3], const double q_d[3], const double qd_d[3],
     *                       const double v[3]{p_arg}, double tau[3]);
     *
     * Inputs (joint side, SI units):
     *   q     measured joint angles [rad] (the encoder)
     *   q_d   desired joint angles [rad]
     *   qd_d  desired joint rates [rad/s]
     *   v     velocity estimate [rad/s] (e.g. the filtered difference of q)
     *   {p_doc}
     * Output:
     *   tau   joint torques [N m], with q~ = q_d - q and q~dot = qd_d - v as in the paper.
     * Returns 0 on success.
     *
     * Call it once per control period. It allocates nothing (its work arrays are on the stack),
     * writes no global, and is reentrant. Compiles with: gcc {flags}
     */
    #ifndef DELTA_CTRL_LAW_H
    #define DELTA_CTRL_LAW_H
    #ifdef __cplusplus
    extern "C" {{
    #endif

    int delta_ctrl_step(const double q[3], const double q_d[3], const double qd_d[3],
                        const double v[3]{p_arg}, double tau[3]);

    #ifdef __cplusplus
    }}
    #endif
    #endif
    """)

_STEP = textwrap.dedent("""
    int delta_ctrl_step(const double q[3], const double q_d[3], const double qd_d[3],
                        const double v[3]{p_arg}, double tau[3]) {{
      const casadi_real* arg[{arg}];
      casadi_real* res[{res}];
      casadi_int iw[{iw}];
      casadi_real w[{w}];
    {clear}{args}
      res[0] = tau;
      return {name}(arg, res, iw, w, 0);
    }}
    """)

_EXAMPLE = textwrap.dedent("""\
    /* example.c: one call of the exported law; build with
     *   gcc -O2 -std=c99 example.c delta_ctrl_law.c -lm -o example && ./example */
    #include <stdio.h>
    #include "delta_ctrl_law.h"

    int main(void) {{
      const double q[3] = {{0.62, 0.62, 0.62}}, q_d[3] = {{0.63, 0.61, 0.62}};
      const double qd_d[3] = {{0.1, 0.0, -0.1}}, v[3] = {{0.05, 0.0, 0.0}};
    {p_decl}  double tau[3];
      if (delta_ctrl_step(q, q_d, qd_d, v{p_call}, tau) != 0) return 1;
      printf("%.17g %.17g %.17g\\n", tau[0], tau[1], tau[2]);
      return 0;
    }}
    """)

_README = textwrap.dedent("""\
    # The control law {law}, as C

    Generated by `delta-ctrl export-c` from the same CasADi expression the simulator uses
    (`delta_ctrl.controllers.control_torque`). The gains are {baked}.

    ## Files

    - `delta_ctrl_law.h`: the one function to call, documented.
    - `delta_ctrl_law.c`: the law (CasADi-generated) and the step function.
    - `example.c`: one call, printing the torques.

    ## Build and call

    ```sh
    gcc {flags} -c delta_ctrl_law.c
    gcc -O2 -std=c99 example.c delta_ctrl_law.c -lm -o example && ./example
    ```

    ```c
    #include "delta_ctrl_law.h"
    /* once per control period (1 ms in the paper): */
    double tau[3];
    int status = delta_ctrl_step(q, q_d, qd_d, v{p_arg_call}, tau);   /* 0: success */
    ```

    Inputs are joint-side SI: `q` measured angles [rad], `q_d` and `qd_d` the reference [rad],
    [rad/s], `v` the velocity estimate [rad/s]; `tau` [N m]. The errors are the paper's,
    q~ = q_d - q and q~dot = qd_d - v. {p_doc}.

    The function allocates nothing (its work arrays live on its stack), writes no global
    and can be called from several threads at once. Torque saturation, the velocity
    filter and the computation delay are the caller's, as on the robot.

    ## Parameter vector (the values used in `example.c`)

    | index | name | value |
    |---|---|---|
    {table}
    """).replace("{p_arg_call}", "{p_call}")
