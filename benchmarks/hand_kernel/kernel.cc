// The hand-written native kernel of jaxdrill 477206d (the model physics written in C++), kept
// unchanged as the speed baseline of benchmarks/generated_kernel.py; not part of the package.

// jaxdrill's native CPU sweep kernel: Tsit5 over W lanes (structure of arrays), each lane
// with its own point, time and step size; a lane whose point finishes takes the next point
// of the group (lane refill). Called from JAX through the XLA FFI (jax.ffi.ffi_call); the
// Python side is jaxdrill/sweeps/native/engine.py, which also documents the coefficient
// columns (COLUMNS there; the enum below must match it, a test checks both).
//
// Model: docs/model.md section 2 (Cartesian lateral coordinates, state x, y, xd, yd, z, zd,
// phi, phid, phi_rt of section 1), exact contact max(0, p) or the smooth surrogate
// delta * softplus(p / delta) (section 2, "Exact and smooth contact"), constant rpm and W_ob.
// Solver: diffrax's Tsit5 (tableau passed in from diffrax.Tsit5.tableau), its RMS error
// norm, its PID defaults as an I-controller (safety 0.9, factormin 0.2, factormax 10,
// exponent 1/5), its Hairer-Norsett-Wanner initial step and its rule for landing on t1,
// Tsit5's own dense output at the save times. No -ffast-math: IEEE float64 throughout.
//
// Vector types and math are in vmath.h: sin, cos, atan of the model are its own inline vector
// functions (vsincos, vatan_own); exp and log1p (smooth contact) and pow (step-size factor) come from
// glibc's libmvec through its documented x86_64 vector ABI (_ZGVdN4v_* for AVX2,
// _ZGVeN8v_* for AVX-512), else scalar libm.

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>

#include "xla/ffi/api/ffi.h"

#include "vmath.h"

namespace ffi = xla::ffi;

// ---------------------------------------------------------------------------------------
// Coefficient columns (engine.COLUMNS) and result codes (jaxdrill.solve.RESULTS).
// ---------------------------------------------------------------------------------------
enum Col {
  EPS, TAU, DMU, MU_D, K_C, S_O, N_B, E_O, C_A, WOB, INV_ML, INV_MA, INV_J, K_A, K_T, C_H, C_T,
  OMEGA, CUT, R_CO, C_W, ARM, A0, AT, AF, ACTIVE, N_COLS
};
enum Code { SUCCESS = 0, MAX_STEPS = 1, NONFINITE = 2, SOLVER_FAILED = 3, INVALID_PARAMS = 4 };
constexpr int N_TAB = 36 + 7 + 7 + 6;  // a (6x6, row s-1 = stage s), b_sol, b_error, c

// Contact law max(0, p) (exact) or delta softplus(p / delta) (smooth), in m.
template <bool SMOOTH>
JD_INLINE vd positive_part(vd p, vd delta) {
  if constexpr (SMOOTH) {
    // jax.nn.softplus(x) = logaddexp(x, 0) = max(x, 0) + log1p(exp(-|x|))
    vd x = p / delta;
    return delta * (vmax(x, vd{}) + vlog1p(vexp(-vabs(x))));
  } else {
    return vmax(p, vd{});
  }
}

// Friction coefficient f(v) of eq. 7 / eq. 12 (docs/model.md section 2).
JD_INLINE vd friction(vd v, const vd* c) {
  return (2.0 / M_PI) * vatan_own(c[EPS] * v) * (c[DMU] / (1.0 + c[TAU] * vabs(v)) + c[MU_D]);
}

// dy/dt of docs/model.md section 2 at the states y[9] of W lanes with coefficients c.
template <bool SMOOTH>
JD_INLINE void rhs(const vd* y, const vd* c, vd delta, vd* out) {
  const vd x = y[0], yy = y[1], xd = y[2], yd = y[3], z = y[4], zd = y[5], phi = y[6], phid = y[7],
           phi_rt = y[8];
  vd sphi, cphi;
  vsincos(phi, sphi, cphi);
  const vd r = vsqrt(x * x + yy * yy);
  const vl has_r = r > 0.0;
  const vd inv_r = 1.0 / sel(has_r, r, bc(1.0));
  const vd sin_d = sel(has_r, (x * sphi - yy * cphi) * inv_r, vd{});
  const vd cos_d = sel(has_r, (x * cphi + yy * sphi) * inv_r, bc(1.0));
  const vd r_theta_dot = sel(has_r, (x * yd - yy * xd) * inv_r, vd{});
  const vd ux = sel(has_r, x * inv_r, vd{}), uy = sel(has_r, yy * inv_r, vd{});
  const vd V = vsqrt(xd * xd + yd * yd);
  // bit-rock (eq. 5-6, contact sign of section 3 item 5)
  const vd p_b = z - c[S_O] * vsin_own(c[N_B] * phi);
  const vd F_ob = c[K_C] * positive_part<SMOOTH>(p_b, delta);
  // With exact contact a force that is zero in every lane needs no friction law: the
  // product is 0 either way (the same bits), and off-rock / off-wall states are common.
  const vd T_ob = (SMOOTH || any(F_ob != 0.0)) ? F_ob * (c[ARM] * friction(phid, c) + c[CUT]) : vd{};
  // wall (eq. 10-13)
  const vd F_cr = c[K_C] * positive_part<SMOOTH>(r - c[C_W], delta);
  const vd F_ct = (SMOOTH || any(F_cr != 0.0)) ? friction(r_theta_dot + c[R_CO] * phid, c) * F_cr : vd{};
  // eq. 19 as k_r = A0 - AT T_ob - AF F_ob (section 3 item 6)
  const vd k_r = c[A0] - c[AT] * T_ob - c[AF] * F_ob;
  // torsion first (eq. 4, section 3 items 3-4)
  const vd phidd = (-c[C_T] * phid - c[K_T] * (phi - phi_rt) - T_ob + c[E_O] * c[C_H] * V * (yd * cphi - xd * sphi)
                    - F_cr * c[E_O] * sin_d - F_ct * (c[R_CO] - c[E_O] * cos_d)) * c[INV_J];
  const vd phid2 = phid * phid;
  const vd xdd = (-k_r * x - c[C_H] * V * xd - F_cr * ux + F_ct * uy) * c[INV_ML]
                 + c[E_O] * (phid2 * cphi + phidd * sphi);
  const vd ydd = (-k_r * yy - c[C_H] * V * yd - F_cr * uy - F_ct * ux) * c[INV_ML]
                 + c[E_O] * (phid2 * sphi - phidd * cphi);
  const vd zdd = (c[WOB] - F_ob - c[C_A] * zd - c[K_A] * z) * c[INV_MA];
  out[0] = xd;
  out[1] = yd;
  out[2] = xdd;
  out[3] = ydd;
  out[4] = zd;
  out[5] = zdd;
  out[6] = phid;
  out[7] = phidd;
  out[8] = c[OMEGA];
}

// Tsit5's 5th-order interpolation weights b_1..b_7 at s in [0, 1] (the polynomials of
// diffrax's Tsit5 interpolation): y(t0 + s h) = y0 + h sum_j b_j(s) f_j.
JD_INLINE void dense_weights(vd s, vd* w) {
  const vd s2 = s * s;
  w[0] = -1.0530884977290216 * s * (s - 1.3299890189751412) * (s2 - 1.4364028541716351 * s + 0.7139816917074209);
  w[1] = 0.1017 * s2 * (s2 - 2.1966568338249754 * s + 1.2949852507374631);
  w[2] = 2.490627285651252793 * s2 * (s2 - 2.38535645472061657 * s + 1.57803468208092486);
  w[3] = -16.54810288924490272 * (s - 1.21712927295533244) * (s - 0.61620406037800089) * s2;
  w[4] = 47.37952196281928122 * (s - 1.203071208372362603) * (s - 0.658047292653547382) * s2;
  w[5] = -34.87065786149660974 * (s - 1.2) * (s - 0.666666666666666667) * s2;
  w[6] = 2.5 * (s - 1.0) * (s - 0.6) * s2;
}

JD_INLINE vd rms9(const vd* v) {
  vd s = vd{};
  for (int i = 0; i < 9; ++i) s += v[i] * v[i];
  return vsqrt(s * (1.0 / 9.0));
}

struct Problem {
  int64_t G, n_save, max_steps;
  const double *P, *Y0, *ts;
  double rtol, atol, delta, t1;
  double a[6][6], b_err[7];
  double *YS, *YF;
  int32_t *code, *nst;
  int64_t executed;
};

template <bool SMOOTH>
static void solve_group(Problem& pb) {
  constexpr double SAFETY = 0.9, FACTORMIN = 0.2, FACTORMAX = 10.0, EXPONENT = 1.0 / 5.0;
  const int64_t G = pb.G, n_save = pb.n_save;
  const double t1 = pb.t1, rtol = pb.rtol, atol = pb.atol;
  // diffrax ends a step that would stop within 100 ULP below t1 on t1.
  double t1_floor = t1;
  for (int i = 0; i < 100; ++i) t1_floor = std::nextafter(t1_floor, -std::numeric_limits<double>::infinity());
  const double tiny = 1e-12 * std::fmax(t1, 1.0);
  const vd delta = bc(pb.delta);

  vd c[N_COLS], y[9], f[9], tprev = vd{}, tnext = vd{};
  for (auto& v : c) v = vd{};
  for (int i = 0; i < 9; ++i) y[i] = f[i] = vd{};
  int64_t pid[W], si[W];
  int32_t nst[W];
  vl act = vl{};
  int64_t next = 0;
  int64_t executed = 0;

  // Finish point `pid[l]` of lane l with `code` (writes y_final, code, steps; the unsaved
  // rest of the window is NaN for a failed point).
  auto finish = [&](int l, int32_t code) {
    const int64_t p = pid[l];
    for (int i = 0; i < 9; ++i) pb.YF[p * 9 + i] = y[i][l];
    if (code == SUCCESS && si[l] < n_save) code = SOLVER_FAILED;
    if (code != SUCCESS)
      for (int64_t k = si[l] * 9; k < n_save * 9; ++k) pb.YS[p * n_save * 9 + k] = std::nan("");
    pb.code[p] = code;
    pb.nst[p] = nst[l];
    act[l] = 0;
    pid[l] = -1;
  };
  // Give lane l the next point of the group (inactive lanes, i.e. invalid parameters, are
  // written at once: the state frozen at y0). Returns whether the lane got a point.
  auto load = [&](int l) -> bool {
    while (next < G) {
      const int64_t p = next++;
      const double* row = pb.P + p * N_COLS;
      const double* y0 = pb.Y0 + p * 9;
      if (row[ACTIVE] == 0.0) {
        for (int64_t k = 0; k < n_save; ++k) std::memcpy(pb.YS + (p * n_save + k) * 9, y0, 9 * sizeof(double));
        std::memcpy(pb.YF + p * 9, y0, 9 * sizeof(double));
        pb.code[p] = INVALID_PARAMS;
        pb.nst[p] = 0;
        continue;
      }
      pid[l] = p;
      for (int k = 0; k < N_COLS; ++k) c[k][l] = row[k];
      for (int i = 0; i < 9; ++i) y[i][l] = y0[i];
      si[l] = 0;
      nst[l] = 0;
      return true;
    }
    pid[l] = -1;
    return false;
  };
  // diffrax's initial step (Hairer-Norsett-Wanner) for the lanes in `fresh`.
  auto init = [&](vl fresh) {
    vd f0[9], f1[9], yi[9], v[9], scale[9];
    rhs<SMOOTH>(y, c, delta, f0);
    for (int i = 0; i < 9; ++i) scale[i] = atol + vabs(y[i]) * rtol;
    for (int i = 0; i < 9; ++i) v[i] = y[i] / scale[i];
    const vd d0 = rms9(v);
    for (int i = 0; i < 9; ++i) v[i] = f0[i] / scale[i];
    const vd d1 = rms9(v);
    const vl small = (d0 < 1e-5) | (d1 < 1e-5);
    const vd h0 = sel(small, bc(1e-6), 0.01 * d0 / sel(small, bc(1.0), d1));
    for (int i = 0; i < 9; ++i) yi[i] = y[i] + h0 * f0[i];
    rhs<SMOOTH>(yi, c, delta, f1);
    for (int i = 0; i < 9; ++i) v[i] = (f1[i] - f0[i]) / scale[i];
    const vd d2 = rms9(v) / h0;
    const vd max_d = vmax(d1, d2);
    const vl flat = max_d <= 1e-15;
    const vd h1 = sel(flat, vmax(bc(1e-6), h0 * 1e-3), vpow(0.01 / sel(flat, bc(1.0), max_d), bc(EXPONENT)));
    const vd tn = vmin(vmin(100.0 * h0, h1), bc(t1));
    for (int i = 0; i < 9; ++i) f[i] = sel(fresh, f0[i], f[i]);
    tprev = sel(fresh, vd{}, tprev);
    tnext = sel(fresh, tn, tnext);
    act = act | fresh;
  };

  {
    vl fresh = vl{};
    for (int l = 0; l < W; ++l) fresh[l] = load(l) ? -1 : 0;
    init(fresh);
  }

  vd F[7][9], yi[9], e[9], w[7], ys[9];
  while (any(act)) {
    executed += W;
    const vd h = tnext - tprev;
    for (int i = 0; i < 9; ++i) F[0][i] = f[i];
    // Stages 2..7 (the field is autonomous: the nodes c never enter); after the loop yi is
    // the last stage's input, the new solution (Tsit5 is ssal), and F[6] = f(y_new) (fsal).
    for (int s = 1; s < 7; ++s) {
      for (int i = 0; i < 9; ++i) {
        vd inc = pb.a[s - 1][0] * F[0][i];
        for (int j = 1; j < s; ++j) inc += pb.a[s - 1][j] * F[j][i];
        yi[i] = y[i] + h * inc;
      }
      rhs<SMOOTH>(yi, c, delta, F[s]);
    }
    // diffrax's error: RMS of y_err / (atol + rtol max(|y0|, |y1|)), y1 -> y0 if not finite.
    vl fin_y = vfinite(yi[0]);
    for (int i = 1; i < 9; ++i) fin_y &= vfinite(yi[i]);
    for (int i = 0; i < 9; ++i) {
      vd err_i = pb.b_err[0] * F[0][i];
      for (int j = 1; j < 7; ++j) err_i += pb.b_err[j] * F[j][i];
      const vd scale_y = sel(fin_y, vmax(vabs(y[i]), vabs(yi[i])), vabs(y[i]));
      e[i] = h * err_i / (atol + rtol * scale_y);
    }
    const vd err = rms9(e);
    const vl finite = fin_y & vfinite(err);
    const vl accept = act & finite & (err < 1.0);
    // I-controller: safety err^(-1/5), clipped to [1, 10] after an accepted step and to
    // [0.2, 0.9] after a rejected one; 0.2 where the error is not finite.
    const vl pos = err > 0.0;
    vd fac = sel(pos, SAFETY * vpow(1.0 / sel(pos, err, bc(1.0)), bc(EXPONENT)), bc(FACTORMAX));
    fac = vmin(vmax(fac, sel(accept, bc(1.0), bc(FACTORMIN))), sel(accept, bc(FACTORMAX), bc(SAFETY)));
    fac = sel(finite, fac, bc(FACTORMIN));

    // Dense output at the save times in (tprev, tnext] of the accepted lanes, in rounds.
    if (any(accept)) {
      for (int round = 0;; ++round) {
        vd tq = vd{};
        vl m = vl{};
        for (int l = 0; l < W; ++l) {
          if (!accept[l]) continue;
          const int64_t k = si[l] + round;
          if (k < n_save && pb.ts[k] <= tnext[l]) {
            m[l] = -1;
            tq[l] = pb.ts[k];
          }
        }
        if (!any(m)) break;
        dense_weights(sel(m, (tq - tprev) / h, vd{}), w);
        for (int i = 0; i < 9; ++i) {
          vd acc = w[0] * F[0][i];
          for (int j = 1; j < 7; ++j) acc += w[j] * F[j][i];
          ys[i] = y[i] + h * acc;
        }
        for (int l = 0; l < W; ++l) {
          if (!m[l]) continue;
          double* out = pb.YS + (pid[l] * n_save + si[l] + round) * 9;
          for (int i = 0; i < 9; ++i) out[i] = ys[i][l];
        }
      }
      for (int l = 0; l < W; ++l) {
        if (!accept[l]) continue;
        while (si[l] < n_save && pb.ts[si[l]] <= tnext[l]) ++si[l];
      }
    }

    // Next step (diffrax's PID controller + its clip to t1): from this step's end if it was
    // accepted, else retried from its start; a step ending within 100 ULP of t1 ends on t1.
    const vd dt = h * fac;
    const vd next_t0 = sel(accept, tnext, tprev);
    vd next_t1 = next_t0 + dt;
    tprev = vmin(next_t0, bc(t1));
    next_t1 = sel(next_t1 > t1_floor, sel(accept, bc(t1), tprev + 0.5 * (bc(t1) - tprev)), next_t1);
    tnext = sel(act, next_t1, tnext);
    for (int i = 0; i < 9; ++i) {
      y[i] = sel(accept, yi[i], y[i]);
      f[i] = sel(accept, F[6][i], f[i]);
    }
    for (int l = 0; l < W; ++l) nst[l] += act[l] ? 1 : 0;

    const vl reached = act & (tprev >= t1);
    const vl collapse = act & ~accept & ~(dt >= tiny);  // also catches a NaN step
    vl over = vl{};
    for (int l = 0; l < W; ++l) over[l] = (act[l] && nst[l] >= pb.max_steps) ? -1 : 0;
    const vl done = reached | collapse | over;
    if (any(done)) {
      vl fresh = vl{};
      for (int l = 0; l < W; ++l) {
        if (!done[l]) continue;
        int32_t code = SUCCESS;
        if (!reached[l]) code = collapse[l] ? (finite[l] ? SOLVER_FAILED : NONFINITE) : MAX_STEPS;
        finish(l, code);
        fresh[l] = load(l) ? -1 : 0;
      }
      if (any(fresh)) init(fresh);
    }
  }
  pb.executed = executed;
}

// ---------------------------------------------------------------------------------------
// FFI handlers
// ---------------------------------------------------------------------------------------
template <bool SMOOTH>
static ffi::Error Tsit5Impl(ffi::Buffer<ffi::F64> params, ffi::Buffer<ffi::F64> y0, ffi::Buffer<ffi::F64> ts,
                            ffi::Buffer<ffi::F64> scalars, ffi::Buffer<ffi::F64> tableau,
                            ffi::ResultBuffer<ffi::F64> ys, ffi::ResultBuffer<ffi::F64> y_final,
                            ffi::ResultBuffer<ffi::S32> code, ffi::ResultBuffer<ffi::S32> num_steps,
                            ffi::ResultBuffer<ffi::S64> executed, int64_t max_steps) {
  auto pd = params.dimensions();
  if (pd.size() != 2 || pd[1] != N_COLS)
    return ffi::Error::InvalidArgument("jaxdrill native: params must have shape (G, " + std::to_string(N_COLS) + ")");
  const int64_t G = pd[0];
  auto yd = y0.dimensions();
  if (yd.size() != 2 || yd[0] != G || yd[1] != 9)
    return ffi::Error::InvalidArgument("jaxdrill native: y0 must have shape (G, 9)");
  if (ts.dimensions().size() != 1 || ts.element_count() < 1)
    return ffi::Error::InvalidArgument("jaxdrill native: ts must be a non-empty 1-D array");
  if (scalars.element_count() != 4)
    return ffi::Error::InvalidArgument("jaxdrill native: scalars must be (rtol, atol, delta, t1)");
  if (tableau.element_count() != N_TAB)
    return ffi::Error::InvalidArgument("jaxdrill native: tableau must have " + std::to_string(N_TAB) + " numbers");
  const int64_t n_save = static_cast<int64_t>(ts.element_count());
  if (ys->element_count() != static_cast<size_t>(G * n_save * 9) || y_final->element_count() != static_cast<size_t>(G * 9) ||
      code->element_count() != static_cast<size_t>(G) || num_steps->element_count() != static_cast<size_t>(G) ||
      executed->element_count() != 1)
    return ffi::Error::InvalidArgument("jaxdrill native: output shapes do not match the inputs");
  if (max_steps <= 0) return ffi::Error::InvalidArgument("jaxdrill native: max_steps must be > 0");

  Problem pb;
  pb.G = G;
  pb.n_save = n_save;
  pb.max_steps = max_steps;
  pb.P = params.typed_data();
  pb.Y0 = y0.typed_data();
  pb.ts = ts.typed_data();
  const double* sc = scalars.typed_data();
  pb.rtol = sc[0];
  pb.atol = sc[1];
  pb.delta = sc[2];
  pb.t1 = sc[3];
  const double* tab = tableau.typed_data();
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 6; ++j) pb.a[i][j] = tab[i * 6 + j];
  for (int j = 0; j < 7; ++j) pb.b_err[j] = tab[36 + 7 + j];
  pb.YS = ys->typed_data();
  pb.YF = y_final->typed_data();
  pb.code = code->typed_data();
  pb.nst = num_steps->typed_data();
  pb.executed = 0;
  if (G > 0) solve_group<SMOOTH>(pb);
  executed->typed_data()[0] = pb.executed;
  return ffi::Error::Success();
}

static ffi::Error ExactImpl(ffi::Buffer<ffi::F64> a, ffi::Buffer<ffi::F64> b, ffi::Buffer<ffi::F64> c,
                            ffi::Buffer<ffi::F64> d, ffi::Buffer<ffi::F64> e, ffi::ResultBuffer<ffi::F64> r0,
                            ffi::ResultBuffer<ffi::F64> r1, ffi::ResultBuffer<ffi::S32> r2,
                            ffi::ResultBuffer<ffi::S32> r3, ffi::ResultBuffer<ffi::S64> r4, int64_t max_steps) {
  return Tsit5Impl<false>(a, b, c, d, e, r0, r1, r2, r3, r4, max_steps);
}
static ffi::Error SmoothImpl(ffi::Buffer<ffi::F64> a, ffi::Buffer<ffi::F64> b, ffi::Buffer<ffi::F64> c,
                             ffi::Buffer<ffi::F64> d, ffi::Buffer<ffi::F64> e, ffi::ResultBuffer<ffi::F64> r0,
                             ffi::ResultBuffer<ffi::F64> r1, ffi::ResultBuffer<ffi::S32> r2,
                             ffi::ResultBuffer<ffi::S32> r3, ffi::ResultBuffer<ffi::S64> r4, int64_t max_steps) {
  return Tsit5Impl<true>(a, b, c, d, e, r0, r1, r2, r3, r4, max_steps);
}

#define JD_TSIT5_BINDING                                                                         \
  ffi::Ffi::Bind()                                                                               \
      .Arg<ffi::Buffer<ffi::F64>>()                                                              \
      .Arg<ffi::Buffer<ffi::F64>>()                                                              \
      .Arg<ffi::Buffer<ffi::F64>>()                                                              \
      .Arg<ffi::Buffer<ffi::F64>>()                                                              \
      .Arg<ffi::Buffer<ffi::F64>>()                                                              \
      .Ret<ffi::Buffer<ffi::F64>>()                                                              \
      .Ret<ffi::Buffer<ffi::F64>>()                                                              \
      .Ret<ffi::Buffer<ffi::S32>>()                                                              \
      .Ret<ffi::Buffer<ffi::S32>>()                                                              \
      .Ret<ffi::Buffer<ffi::S64>>()                                                              \
      .Attr<int64_t>("max_steps")

XLA_FFI_DEFINE_HANDLER_SYMBOL(JaxdrillTsit5Exact, ExactImpl, JD_TSIT5_BINDING);
XLA_FFI_DEFINE_HANDLER_SYMBOL(JaxdrillTsit5Smooth, SmoothImpl, JD_TSIT5_BINDING);

// The kernel's transcendentals on an array (for the accuracy test): out rows sin, cos,
// atan, exp, log1p, sqrt of x.
static ffi::Error VmathImpl(ffi::Buffer<ffi::F64> x, ffi::ResultBuffer<ffi::F64> out) {
  const int64_t n = static_cast<int64_t>(x.element_count());
  if (out->element_count() != static_cast<size_t>(6 * n))
    return ffi::Error::InvalidArgument("jaxdrill native: vmath output must have shape (6, n)");
  const double* xp = x.typed_data();
  double* o = out->typed_data();
  for (int64_t s = 0; s < n; s += W) {
    vd v = vd{};
    const int64_t m = std::min<int64_t>(W, n - s);
    for (int l = 0; l < m; ++l) v[l] = xp[s + l];
    const vd r[6] = {vsin_own(v), vcos_own(v), vatan_own(v), vexp(v), vlog1p(v), vsqrt(v)};
    for (int k = 0; k < 6; ++k)
      for (int l = 0; l < m; ++l) o[k * n + s + l] = r[k][l];
  }
  return ffi::Error::Success();
}
XLA_FFI_DEFINE_HANDLER_SYMBOL(JaxdrillVmath, VmathImpl,
                              ffi::Ffi::Bind().Arg<ffi::Buffer<ffi::F64>>().Ret<ffi::Buffer<ffi::F64>>());

extern "C" const char* jaxdrill_native_info() {
  static const std::string s = std::string("isa=") + JD_ISA + " lanes=" + std::to_string(W) +
                               " columns=" + std::to_string(N_COLS) + " tableau=" + std::to_string(N_TAB);
  return s.c_str();
}
