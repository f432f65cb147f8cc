"""Plausible ranges of the `DrillString` fields: where real rigs, strings and rocks lie.

A value outside its range is not an error (the model still computes), but the answer is
about a drill string nobody drills with: `DrillString` warns once (`PlausibilityWarning`)
and a sweep flags such points in its record (metric `implausible`). The hard limits,
where the model itself stops meaning anything, are `PARAMETER_INFO[...].valid` and the
relations checked by `DrillString` (docs/model.md section 4).

Sources, abbreviated in the table: "paper" = the paper's Tables 1-2 and the ranges its
figures sweep; "API" = the standard sizes of API RP 7G / Spec 7-1 drill pipe, drill
collars and bits; "practice" = the usual figures of drilling-engineering textbooks
(Bourgoyne et al., *Applied Drilling Engineering*; Mitchell & Miska, *Fundamentals of
Drilling Engineering*): rig speeds, bit loads, mud properties, friction factors.
"""

from __future__ import annotations

__all__ = ["PLAUSIBLE", "PlausibilityWarning"]


class PlausibilityWarning(UserWarning):
    """A `DrillString` field lies outside its plausible range (`PARAMETER_INFO[name].plausible`)."""


# name: (low, high, source), in the field's model unit (SI; rpm in rev/min).
PLAUSIBLE = {
    "E": (60e9, 230e9, "aluminium (≈70 GPa) to steel (≈210 GPa) pipe and collars; paper 210 GPa"),
    "G": (25e9, 90e9, "aluminium (≈26 GPa) to steel (≈80 GPa); paper 78 GPa"),
    "rho": (2600.0, 8100.0, "aluminium (2700) to steel (7850 kg/m³); paper 7850"),
    "rho_fl": (0.0, 2400.0, "air/foam (≈0) to the heaviest muds (≈2.3 sg, 19 ppg); paper 1500 kg/m³"),
    "e_o": (0.0, 0.05, "mass-centre offset of straight to bent or worn collars: mm to a few cm; paper 12.7 mm"),
    "c1": (0.0, 1e-7, "fit of the ROP law eq. 9 (paper 1.35e-8): same order of magnitude"),
    "c2": (-1e-3, 1e-3, "offset of the ROP fit (paper −1.9e-4 m/s): |c2| up to a few m/h"),
    "mu_fl": (1e-3, 0.5, "water (1 mPa s) to viscous muds (0.1-0.3 Pa s); paper 0.2 Pa s"),
    "mu_e": (0.05, 1.0, "bit-rock and wall friction factors 0.1-0.6 in practice (cased 0.2-0.3, open hole "
                        "0.3-0.5); paper 0.35"),
    "mu_d": (0.05, 1.0, "as mu_e, the dynamic value a little lower; paper 0.30"),
    "c_a": (0.0, 1e5, "lumped axial damping of the string (paper 4000 N s/m): up to a few 10⁴"),
    "c_am": (0.0, 3.0, "added mass of a cylinder: 1 unconfined, ≈2-3 in a tight annulus; paper 1.7"),
    "c_d": (0.0, 3.0, "cross-flow drag of a cylinder, ≈1 (0.5-2 over Reynolds numbers); paper 1"),
    "zeta": (0.0, 1.0, "bit cutting coefficient of eq. 6; paper 0.1"),
    "k_c": (1e6, 1e10, "bit-rock and collar-wall contact stiffness, soft to hard formations; paper 2.5e7 N/m"),
    "s_o": (0.0, 0.01, "rock-surface undulation of a few mm at most; paper 1 mm"),
    "n_b": (1.0, 10.0, "roller-cone bits 3 cones, PDC bits 3-9 blades; paper 3"),
    "l_bha": (10.0, 500.0, "BHA lengths 30-300 m in practice; paper 300 m"),
    "l_dp": (100.0, 12_000.0, "drill-pipe length up to the deepest wells (≈12 km); the paper sweeps 100-10 000 m"),
    "d_dp_in": (0.03, 0.2, "API drill pipe 2 3/8-6 5/8 in OD, walls 7-20 mm; paper 135.8 mm"),
    "d_dp_out": (0.05, 0.2, "API drill pipe 2 3/8-6 5/8 in (60-168 mm) OD; paper 168.3 mm"),
    "d_co_in": (0.02, 0.12, "drill-collar bores 1 1/4-3 1/2 in (API); paper 76.2 mm"),
    "d_co_out": (0.07, 0.3, "API drill collars 3 1/8-11 in (79-279 mm) OD; paper 228.6 mm"),
    "d_well": (0.1, 0.92, "bit sizes 4 1/2-36 in (API); paper 381 mm (15 in), Fig. 9 up to 26 in"),
    "wob": (0.0, 400e3, "weight on bit 0-90 klbf (0-400 kN) on the largest bits; the paper uses 22-89 kN"),
    "rpm": (1.0, 300.0, "rotary-table and top-drive speeds 20-250 rpm in practice; the paper sweeps 10-80"),
    "eps": (1.0, 1e4, "regularisation of the friction law (not given by the paper; 100 here): "
                      "below ≈1 the law is no longer Coulomb-like at drilling speeds"),
    "tau": (0.0, 1000.0, "decay of the friction law (not given by the paper; 10 here)"),
    "c_a_pipe": (0.0, 50.0, "viscous drag of the mud on the pipe, per metre (not in the paper): c/(2 ρ A_p ω) is the "
                            "damping ratio of a pipe mode, 10 N s/m per m ≈ 7 % of critical for the first axial mode "
                            "at 5000 m, 50 ≈ 35 %; field estimates of axial damping ratios are a few to ~20 %"),
}
"""Field -> (low, high, source): the plausible range of each `DrillString` field in its model
unit (SI, `rpm` in rev/min); outside it a `PlausibilityWarning` (docs/model.md section 4)."""
