"""The layout of the generated C++ (`codegen.py` emits the statements, this module writes
them out): the dependency analysis that splits the lane constants (`<prefix>_pre`, once per
point) from the per-evaluation code (`<prefix>_rhs`), drops dead statements, turns divisions
by a lane constant or by a repeated denominator into reciprocals, and wraps the costly factor
of a product with an exact contact force into a guard that skips it where the force is 0 in
every lane. It reads the emitter's statements (`const vd tN = ...;`), its boolean names and
its guard candidates; it imports nothing of jaxdrill.
"""

from __future__ import annotations

import re

__all__ = ["write"]

_TOKEN = re.compile(r"\bt\d+\b")
_DIV = re.compile(r"^const vd (t\d+) = \((\S+) / (t\d+)\);$")
_COSTLY = ("vatan_own", "vexp", "vlog1p", "vsqrt", "vsin_own", "vcos_own", " / ")


def _statements(w) -> tuple[list, dict, dict]:
    """(order, name -> [lane constant, line], name -> the names it reads)."""
    order, stmt = [], {}
    for is_const, line in w.lines:
        name = line.split(" ", 3)[2]
        stmt[name] = [is_const, line]
        order.append(name)
    deps = {n: set(_TOKEN.findall(stmt[n][1].split("=", 1)[1])) for n in order}
    return order, stmt, deps


def _reciprocals(order, stmt, deps) -> None:
    """x / d becomes x * (1/d) where d is a lane constant (the reciprocal is then computed
    once per point) or divides more than once (r of the kinematics): one division instead of
    several; within an ulp of XLA's quotient."""
    divs: dict[str, list] = {}
    for n in order:
        m = _DIV.match(stmt[n][1])
        if m:
            divs.setdefault(m.group(3), []).append((n, m.group(2)))
    for d, uses in divs.items():
        if not (stmt[d][0] or len(uses) > 1):
            continue
        r = f"r{d[1:]}"
        stmt[r] = [stmt[d][0], f"const vd {r} = (1.0 / {d});"]
        deps[r] = {d}
        order.insert(order.index(d) + 1, r)
        for n, x in uses:
            stmt[n][1] = f"const vd {n} = ({x} * {r});"
            deps[n] = ({x} & set(stmt)) | {r}


def _guard_blocks(w, rhs_names, deps, outputs) -> dict:
    """product -> the statements only its costly factor needs (computed inside the guard)."""
    users: dict[str, set] = {}
    for n in rhs_names:
        for d in deps[n]:
            users.setdefault(d, set()).add(n)
    for d in outputs:
        users.setdefault(d, set()).add("out")
    rhs, blocks, taken = set(rhs_names), {}, set()
    for prod, (z, other) in w.guards.items():
        if prod not in rhs or other not in rhs or users.get(other) != {prod}:
            continue
        cone, grew = {other}, True
        while grew:
            grew = False
            for n in list(cone):
                for d in deps[n]:
                    if d in rhs and d not in cone and d not in taken and users.get(d, set()) <= cone:
                        cone.add(d)
                        grew = True
        if cone & taken:
            continue
        blocks[prod] = cone
        taken |= cone
    return blocks


def _body(w, stmt, rhs_names, blocks) -> list:
    """jd_rhs's statements in order, each guarded product as `if (any(z != 0)) { ... }`."""
    inside = set().union(*blocks.values()) if blocks else set()
    body = []
    for n in rhs_names:
        if n in inside:
            continue
        if n in blocks and any(_costly(stmt[c][1]) for c in blocks[n]):
            z = w.guards[n][0]
            body.append(f"vd {n} = vd{{}};  // {z} is 0 in every lane: the other factor is not needed")
            body.append(f"if (any({z} != 0.0)) {{")
            body += ["  " + stmt[c][1] for c in rhs_names if c in blocks[n]]
            body.append("  " + stmt[n][1].replace(f"const vd {n} =", f"{n} =", 1))
            body.append("}")
        elif n in blocks:
            body += [stmt[c][1] for c in rhs_names if c in blocks[n]] + [stmt[n][1]]
        else:
            body.append(stmt[n][1])
    return body


def _costly(line: str) -> bool:
    return any(op in line.split("=", 1)[1] for op in _COSTLY)


def write(w, dy: list, n_state: int, n_in: int, active_col: int, prefix: str) -> tuple[str, int]:
    """The C++ source of `w`'s statements with outputs `dy`, and the number of lane
    constants: statements split into the lane constants the per-evaluation code needs
    (`k[]`) and the rest, dead statements dropped, reciprocals and zero guards applied."""
    order, stmt, deps = _statements(w)
    _reciprocals(order, stmt, deps)
    live, todo = set(), [d for d in dy if d in stmt]
    while todo:
        n = todo.pop()
        if n not in live:
            live.add(n)
            todo.extend(deps[n])
    rhs_names = [n for n in order if n in live and not stmt[n][0]]
    needed_const = sorted({d for n in rhs_names for d in deps[n] if stmt[d][0]} |
                          {d for d in dy if d in stmt and stmt[d][0]}, key=order.index)
    # Literals and input columns are re-read in jd_rhs (the compiler folds the literals);
    # only computed lane constants go through k[].
    direct = {n for n in needed_const if not deps[n]}
    stored = [n for n in needed_const if n not in direct]
    slot = {n: i for i, n in enumerate(stored)}
    pre_lines = [stmt[n][1] for n in order if n in live and stmt[n][0]]
    pre_lines += [f"k[{slot[n]}] = {_vd(n, w)};" for n in stored]
    body = [stmt[n][1] for n in needed_const if n in direct]
    body += [f"const {'vl' if n in w.boolean else 'vd'} {n} = {_from_k(n, slot[n], w)};" for n in stored]
    body += _body(w, stmt, rhs_names, _guard_blocks(w, rhs_names, deps, [d for d in dy if d in stmt]))
    body += [f"out[{i}] = {d};" for i, d in enumerate(dy)]
    n_pre = max(len(stored), 1)
    big = prefix.upper()
    lines = [
        "// Generated by jaxdrill.sweeps.native.codegen from JAX: do not edit.",
        f"constexpr int {big}_N_STATE = {n_state};",
        f"constexpr int {big}_N_IN = {n_in};",
        f"constexpr int {big}_N_PRE = {n_pre};",
        f"constexpr int {big}_ACTIVE = {active_col};",
        f"JD_INLINE void {prefix}_pre(const vd* c, vd* k) {{",
        "  (void)c; (void)k;",
        *("  " + ln for ln in pre_lines),
        "}",
        f"JD_INLINE void {prefix}_rhs(vd t, const vd* y, const vd* c, const vd* k, vd* out) {{",
        "  (void)t; (void)y; (void)c; (void)k;",
        *("  " + ln for ln in body),
        "}",
        "",
    ]
    return "\n".join(lines), n_pre


def _vd(name, w):  # a lane constant stored in k[] (booleans as 0/1 doubles)
    return f"sel({name}, bc(1.0), bc(0.0))" if name in w.boolean else name


def _from_k(name, i, w):
    return f"(k[{i}] != 0.0)" if name in w.boolean else f"k[{i}]"
