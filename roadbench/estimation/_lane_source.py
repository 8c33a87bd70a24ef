"""Writes ``_lane_kernels.py``: the modal pass unrolled for the objective's usual shapes.

``_kernels._modal_pass_py`` loops over modes, outputs and channels of any size; its
per-sample state and output sums go through memory between those loops. For the shapes
the objectives evaluate millions of times (6 MVE channels, 2 objective outputs, J1/J2
alone or J1W with a 2-section low-pass) this module writes the same pass with every loop
over slots, outputs and channels unrolled, so that the only loop inside a time step is
over a block of 16 candidates (``LANES``): LLVM then vectorises that loop whole and keeps
a candidate's modal state and outputs in registers for the step.

A slot holds one complex mode of the steady filter (a pole pair, ``xi`` its real and
imaginary part) or two real modes (one in each part):
``xr' = LR xr - LI xi + UR y``, ``xi' = LD xi + LI xr + UI y``, with ``LD = LR`` for a
complex mode and ``LI = 0`` for two real ones; a candidate's output takes
``CR xr - CI xi`` of each slot. An 8-state filter fills exactly 4 slots whatever its
number of real poles (the generic kernel needs up to 8: the low-noise filters of ideal
sensors have 4-6 real poles). Same sums as the generic kernel in the same order (fastmath
as there), so the two agree to round-off (tests).

Run ``python -m roadbench.estimation._lane_source`` after changing this file; a test
checks that the committed ``_lane_kernels.py`` is what :func:`render` writes.
"""

from __future__ import annotations

from pathlib import Path

#: Candidates per block: the vectorised loop's trip count (LLVM vectorises a loop that
#: needs run-time alias checks only from 16 iterations on).
LANES = 16
#: (slots S, MVE channels m, outputs Q, objective outputs q2, low-pass sections or 0
#: for no wheelbase energy) of the generated kernels.
#: 4 slots only: an 8-slot J1W loop needed more run-time alias checks than LLVM allows
#: and ran unvectorised, 2.2x slower than the generic pass (measured); packing real
#: modes two to a slot makes 4 enough for every 8-state filter.
VARIANTS = ((4, 6, 2, 2, 0), (4, 6, 4, 2, 2))


def kernel_name(S: int, m: int, Q: int, q2: int, ns: int) -> str:
    """Name of the generated kernel for one variant."""
    return f"lane_pass_s{S}_m{m}_q{Q}_j{q2}_w{ns}"


def layout(S: int, m: int, Q: int, q2: int, ns: int) -> dict[str, int]:
    """Row offsets of the packed arrays (each row ``LANES`` wide, per block):
    coefficients ``DF`` (direct term, row ``j Q + q``), ``CR``/``CI`` (output
    coefficients, ``s Q + q``), ``LR``/``LI``/``LD`` (the slot's recursion, ``s``: see
    the module docstring), ``UR``/``UI`` (modal drive, ``s m + j``), ``NCO`` rows; state
    ``XR``/``XI`` (slots), ``JJ`` (J1), ``OUT`` (outputs q2.. of the step), ``NST`` rows;
    wheelbase ``PREV``, ``E0``, ``SE``, ``GG``, ``GH``, ``Z0``, ``Z1`` (ns each), ``NW``
    rows."""
    lay = {"DF": 0}
    lay["CR"] = lay["DF"] + m * Q
    lay["CI"] = lay["CR"] + S * Q
    lay["LR"] = lay["CI"] + S * Q
    lay["LI"] = lay["LR"] + S
    lay["LD"] = lay["LI"] + S
    lay["UR"] = lay["LD"] + S
    lay["UI"] = lay["UR"] + S * m
    lay["NCO"] = lay["UI"] + S * m
    lay.update(XR=0, XI=S, JJ=2 * S, OUT=2 * S + 1, NST=2 * S + 1 + max(Q - q2, 1))
    lay.update(PREV=0, E0=1, SE=2, GG=3, GH=4, Z0=5, Z1=5 + ns, NW=5 + 2 * ns)
    return lay


def _sum(first: str | None, terms: list[str]) -> str:
    """``((first + t0) + t1) + ...`` as the generic kernel nests it."""
    expr = first
    for t in terms:
        expr = t if expr is None else f"({expr} + {t})"
    return expr if expr is not None else "0.0"


def _variant(S: int, m: int, Q: int, q2: int, ns: int) -> list[str]:
    L = LANES
    lay = layout(S, m, Q, q2, ns)
    m3, S2 = m - m % 3, S - S % 2

    def co(row: int) -> str:
        return f"co[cb + {row * L} + ln]"

    def st(row: int) -> str:
        return f"st[xb + {row * L} + ln]"

    def wv(row: int) -> str:
        return f"wst[wb + {row * L} + ln]"

    out = [
        "",
        "",
        f"def {kernel_name(S, m, Q, q2, ns)}(y, co, st, meas, weights, nb, i0, frac, sos, h,",
        "        wst, fbuf):",
        f'    """S={S}, m={m}, Q={Q}, q2={q2}, {ns} low-pass sections (generated)."""',
        "    n = y.shape[0]",
    ]
    out += [f"    w{q} = weights[{q}]" for q in range(q2)]
    if ns:
        out += ["    n_ov = h.size", "    ring = i0 + 2", "    gw = 1.0 - frac"]
        for s in range(ns):
            out.append(f"    s{s}0, s{s}1, s{s}2, s{s}4, s{s}5 = "
                       f"sos[{s}, 0], sos[{s}, 1], sos[{s}, 2], sos[{s}, 4], sos[{s}, 5]")
    out.append("    for k in range(n):")
    out += [f"        y{j} = y[k, {j}]" for j in range(m)]
    out += [f"        m{q} = meas[k, {q}]" for q in range(q2)]
    out += ["        for b in range(nb):",
            f"            cb = b * {lay['NCO'] * L}",
            f"            xb = b * {lay['NST'] * L}",
            f"            for ln in range({L}):"]
    ind = " " * 16
    for s in range(S):
        out.append(f"{ind}xr{s} = {st(lay['XR'] + s)}")
        out.append(f"{ind}xi{s} = {st(lay['XI'] + s)}")
    for q in range(Q):
        # direct term over j (triples first, the first from 0.0), then the mode pairs
        expr = None
        for j in range(0, m3, 3):
            tr = [f"{co(lay['DF'] + (j + d) * Q + q)} * y{j + d}" for d in range(3)]
            expr = _sum("0.0" if expr is None else f"o{q}", tr)
            out.append(f"{ind}o{q} = {expr}")
        for j in range(m3, m):
            expr = _sum("0.0" if expr is None else f"o{q}",
                        [f"{co(lay['DF'] + j * Q + q)} * y{j}"])
            out.append(f"{ind}o{q} = {expr}")
        if expr is None:
            out.append(f"{ind}o{q} = 0.0")

        def term(s: int, q: int = q) -> str:
            return (f"({co(lay['CR'] + s * Q + q)} * xr{s} - "
                    f"{co(lay['CI'] + s * Q + q)} * xi{s})")

        for s in range(0, S2, 2):
            out.append(f"{ind}o{q} = {_sum(f'o{q}', [term(s), term(s + 1)])}")
        for s in range(S2, S):
            out.append(f"{ind}o{q} = {_sum(f'o{q}', [term(s)])}")
    jj = st(lay["JJ"])
    for q in range(q2):
        out.append(f"{ind}e{q} = o{q} - m{q}")
    out.append(f"{ind}{jj} = {_sum(jj, [f'w{q} * e{q} * e{q}' for q in range(q2)])}")
    for q in range(q2, Q):
        out.append(f"{ind}{st(lay['OUT'] + q - q2)} = o{q}")
    for s in range(S):
        lr, li, ld = co(lay["LR"] + s), co(lay["LI"] + s), co(lay["LD"] + s)
        for part, base in (("r", f"({lr} * xr{s} - {li} * xi{s})"),
                           ("i", f"({ld} * xi{s} + {li} * xr{s})")):
            u = lay["UR"] if part == "r" else lay["UI"]
            first = True
            for j in range(0, m3, 3):
                tr = [f"{co(u + s * m + j + d)} * y{j + d}" for d in range(3)]
                out.append(f"{ind}n{part}{s} = {_sum(base if first else f'n{part}{s}', tr)}")
                first = False
            for j in range(m3, m):
                tr = [f"{co(u + s * m + j)} * y{j}"]
                out.append(f"{ind}n{part}{s} = {_sum(base if first else f'n{part}{s}', tr)}")
                first = False
            if first:
                out.append(f"{ind}n{part}{s} = {base}")
    for s in range(S):
        out.append(f"{ind}{st(lay['XR'] + s)} = nr{s}")
        out.append(f"{ind}{st(lay['XI'] + s)} = ni{s}")
    if ns:
        front, rear = st(lay["OUT"]), st(lay["OUT"] + 1)
        out += [
            "        kk = k - i0 - 1",
            "        if kk >= 0 and kk < n_ov:",
            "            slot = kk % ring",
            "            hk = h[kk]",
            "            first = kk == 0",
            "            for b in range(nb):",
            f"                xb = b * {lay['NST'] * L}",
            f"                wb = b * {lay['NW'] * L}",
            f"                fb = (slot * nb + b) * {L}",
            f"                for ln in range({L}):",
        ]
        ind = " " * 20
        out += [
            f"{ind}xw = fbuf[fb + ln] - (gw * {wv(lay['PREV'])} + frac * {rear})",
            f"{ind}e0 = xw if first else {wv(lay['E0'])}",
            f"{ind}{wv(lay['E0'])} = e0",
            f"{ind}{wv(lay['SE'])} += xw",
            f"{ind}xw -= e0",
        ]
        for s in range(ns):
            z0, z1 = wv(lay["Z0"] + s), wv(lay["Z1"] + s)
            out += [
                f"{ind}yv = s{s}0 * xw + {z0}",
                f"{ind}{z0} = s{s}1 * xw - s{s}4 * yv + {z1}",
                f"{ind}{z1} = s{s}2 * xw - s{s}5 * yv",
                f"{ind}xw = yv",
            ]
        out += [
            f"{ind}{wv(lay['GG'])} += xw * xw",
            f"{ind}{wv(lay['GH'])} += xw * hk",
            "        ws = k % ring",
            "        for b in range(nb):",
            f"            xb = b * {lay['NST'] * L}",
            f"            wb = b * {lay['NW'] * L}",
            f"            fb = (ws * nb + b) * {L}",
            f"            for ln in range({L}):",
            f"                fbuf[fb + ln] = {front}",
            f"                {wv(lay['PREV'])} = {rear}",
        ]
    return out


def render() -> str:
    """The text of ``_lane_kernels.py``."""
    lines = [
        "# ruff: noqa: E501  (generated: one sum per line)",
        '"""Generated by ``python -m roadbench.estimation._lane_source``: do not edit.',
        "",
        "The modal pass of ``_kernels._modal_pass_py`` unrolled for fixed shapes, one block",
        f"of {LANES} candidates per inner loop (see ``_lane_source``). Plain Python: compiled",
        "by ``_kernels`` (numba, fastmath, cached) when numba is available.",
        '"""',
        "",
        f"LANES = {LANES}",
        f"VARIANTS = {VARIANTS!r}",
    ]
    for v in VARIANTS:
        lines += _variant(*v)
    return "\n".join(lines) + "\n"


TARGET = Path(__file__).with_name("_lane_kernels.py")

if __name__ == "__main__":
    TARGET.write_text(render())
    print(f"wrote {TARGET}")
