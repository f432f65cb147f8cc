// jaxdrill's native CPU sweep kernel: Tsit5 over W lanes (structure of arrays), each lane
// with its own point, time and step size; a lane whose point finishes takes the next point
// of the group (lane refill). Called from JAX through the XLA FFI (jax.ffi.ffi_call); the
// Python side is jaxdrill/sweeps/native/engine.py, which also documents the coefficient
// columns (COLUMNS there; the enum below must match it, a test checks both).
//
// Model: generated from the JAX vector field (codegen.py) into the header named by JD_MODEL
// (with Tsit5's dense-output weights, generated from diffrax's interpolation):
// `jd_pre` (the lane constants, once per point) and `jd_rhs` (dy/dt), the state size
// JD_N_STATE, the input columns JD_N_IN (the flattened leaves of one lane's field) and the
// column JD_ACTIVE of the lane's `active` flag (-1: none). No physics is written here.
// Solver: diffrax's Tsit5 (tableau passed in from diffrax.Tsit5.tableau), its RMS error
// norm, its PID controller as an I-controller (safety, factormin, factormax and exponent
// passed in from diffrax.PIDController), its Hairer-Norsett-Wanner initial step and its
// rule for landing on t1, Tsit5's dense output at the save times. No -ffast-math:
// IEEE float64 throughout.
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
#include JD_MODEL

namespace ffi = xla::ffi;

// ---------------------------------------------------------------------------------------
// Sizes from the generated model, result codes (jaxdrill.solve.RESULTS).
// ---------------------------------------------------------------------------------------
constexpr int NS = JD_N_STATE;
constexpr int N_COLS = JD_N_IN;
enum Code { SUCCESS = 0, MAX_STEPS = 1, NONFINITE = 2, SOLVER_FAILED = 3, INVALID_PARAMS = 4 };
constexpr int N_TAB = 36 + 7 + 7 + 6;  // a (6x6, row s-1 = stage s), b_sol, b_error, c
constexpr int N_SCALARS = 7;            // rtol, atol, t1, safety, factormin, factormax, exponent

// Tsit5's dense-output weights b_1..b_7 at s in [0, 1]: y(t0 + s h) = y0 + h sum_j b_j(s) f_j,
// generated from diffrax's own interpolation (codegen.dense_output) into the JD_MODEL header.
JD_INLINE void dense_weights(vd s, vd* w) {
  vd k[JD_DENSE_N_PRE];
  jd_dense_pre(nullptr, k);  // its constants (folded by the compiler)
  jd_dense_rhs(s, nullptr, nullptr, k, w);
}

JD_INLINE vd rms(const vd* v) {
  vd s = vd{};
  for (int i = 0; i < NS; ++i) s += v[i] * v[i];
  return vsqrt(s * (1.0 / NS));
}

struct Problem {
  int64_t G, n_save, max_steps;
  const double *P, *Y0, *ts;
  double rtol, atol, t1, safety, factormin, factormax, exponent;
  double a[6][6], b_err[7], c[6];
  double *YS, *YF;
  int32_t *code, *nst;
  int64_t executed;
};

static void solve_group(Problem& pb) {
  const double SAFETY = pb.safety, FACTORMIN = pb.factormin, FACTORMAX = pb.factormax, EXPONENT = pb.exponent;
  const int64_t G = pb.G, n_save = pb.n_save;
  const double t1 = pb.t1, rtol = pb.rtol, atol = pb.atol;
  // diffrax ends a step that would stop within 100 ULP below t1 on t1.
  double t1_floor = t1;
  for (int i = 0; i < 100; ++i) t1_floor = std::nextafter(t1_floor, -std::numeric_limits<double>::infinity());
  const double tiny = 1e-12 * std::fmax(t1, 1.0);

  vd c[N_COLS], k[JD_N_PRE], y[NS], f[NS], tprev = vd{}, tnext = vd{};
  for (auto& v : c) v = vd{};
  for (auto& v : k) v = vd{};
  for (int i = 0; i < NS; ++i) y[i] = f[i] = vd{};
  int64_t pid[W], si[W];
  int32_t nst[W];
  vl act = vl{};
  int64_t next = 0;
  int64_t executed = 0;

  // Finish point `pid[l]` of lane l with `code` (writes y_final, code, steps; the unsaved
  // rest of the window is NaN for a failed point).
  auto finish = [&](int l, int32_t code) {
    const int64_t p = pid[l];
    for (int i = 0; i < NS; ++i) pb.YF[p * NS + i] = y[i][l];
    if (code == SUCCESS && si[l] < n_save) code = SOLVER_FAILED;
    if (code != SUCCESS)
      for (int64_t q = si[l] * NS; q < n_save * NS; ++q) pb.YS[p * n_save * NS + q] = std::nan("");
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
      const double* y0 = pb.Y0 + p * NS;
      if (JD_ACTIVE >= 0 && row[JD_ACTIVE >= 0 ? JD_ACTIVE : 0] == 0.0) {
        for (int64_t q = 0; q < n_save; ++q) std::memcpy(pb.YS + (p * n_save + q) * NS, y0, NS * sizeof(double));
        std::memcpy(pb.YF + p * NS, y0, NS * sizeof(double));
        pb.code[p] = INVALID_PARAMS;
        pb.nst[p] = 0;
        continue;
      }
      pid[l] = p;
      for (int q = 0; q < N_COLS; ++q) c[q][l] = row[q];
      for (int i = 0; i < NS; ++i) y[i][l] = y0[i];
      si[l] = 0;
      nst[l] = 0;
      return true;
    }
    pid[l] = -1;
    return false;
  };
  // diffrax's initial step (Hairer-Norsett-Wanner) for the lanes in `fresh` (which start at
  // t = 0); first the lane constants of the new points (jd_pre is a function of c alone, so
  // recomputing it for the other lanes changes nothing there).
  auto init = [&](vl fresh) {
    jd_pre(c, k);
    vd f0[NS], f1[NS], yi[NS], v[NS], scale[NS];
    jd_rhs(vd{}, y, c, k, f0);
    for (int i = 0; i < NS; ++i) scale[i] = atol + vabs(y[i]) * rtol;
    for (int i = 0; i < NS; ++i) v[i] = y[i] / scale[i];
    const vd d0 = rms(v);
    for (int i = 0; i < NS; ++i) v[i] = f0[i] / scale[i];
    const vd d1 = rms(v);
    const vl small = (d0 < 1e-5) | (d1 < 1e-5);
    const vd h0 = sel(small, bc(1e-6), 0.01 * d0 / sel(small, bc(1.0), d1));
    for (int i = 0; i < NS; ++i) yi[i] = y[i] + h0 * f0[i];
    jd_rhs(h0, yi, c, k, f1);
    for (int i = 0; i < NS; ++i) v[i] = (f1[i] - f0[i]) / scale[i];
    const vd d2 = rms(v) / h0;
    const vd max_d = vmax(d1, d2);
    const vl flat = max_d <= 1e-15;
    const vd h1 = sel(flat, vmax(bc(1e-6), h0 * 1e-3), vpow(0.01 / sel(flat, bc(1.0), max_d), bc(EXPONENT)));
    const vd tn = vmin(vmin(100.0 * h0, h1), bc(t1));
    for (int i = 0; i < NS; ++i) f[i] = sel(fresh, f0[i], f[i]);
    tprev = sel(fresh, vd{}, tprev);
    tnext = sel(fresh, tn, tnext);
    act = act | fresh;
  };

  {
    vl fresh = vl{};
    for (int l = 0; l < W; ++l) fresh[l] = load(l) ? -1 : 0;
    init(fresh);
  }

  vd F[7][NS], yi[NS], e[NS], w[7], ys[NS];
  while (any(act)) {
    executed += W;
    const vd h = tnext - tprev;
    for (int i = 0; i < NS; ++i) F[0][i] = f[i];
    // Stages 2..7 at t0 + c_s h; after the loop yi is the last stage's input, the new
    // solution (Tsit5 is ssal), and F[6] = f(y_new) (fsal).
    for (int s = 1; s < 7; ++s) {
      for (int i = 0; i < NS; ++i) {
        vd inc = pb.a[s - 1][0] * F[0][i];
        for (int j = 1; j < s; ++j) inc += pb.a[s - 1][j] * F[j][i];
        yi[i] = y[i] + h * inc;
      }
      jd_rhs(tprev + pb.c[s - 1] * h, yi, c, k, F[s]);
    }
    // diffrax's error: RMS of y_err / (atol + rtol max(|y0|, |y1|)), y1 -> y0 if not finite.
    vl fin_y = vfinite(yi[0]);
    for (int i = 1; i < NS; ++i) fin_y &= vfinite(yi[i]);
    for (int i = 0; i < NS; ++i) {
      vd err_i = pb.b_err[0] * F[0][i];
      for (int j = 1; j < 7; ++j) err_i += pb.b_err[j] * F[j][i];
      const vd scale_y = sel(fin_y, vmax(vabs(y[i]), vabs(yi[i])), vabs(y[i]));
      e[i] = h * err_i / (atol + rtol * scale_y);
    }
    const vd err = rms(e);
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
        for (int i = 0; i < NS; ++i) {
          vd acc = w[0] * F[0][i];
          for (int j = 1; j < 7; ++j) acc += w[j] * F[j][i];
          ys[i] = y[i] + h * acc;
        }
        for (int l = 0; l < W; ++l) {
          if (!m[l]) continue;
          double* out = pb.YS + (pid[l] * n_save + si[l] + round) * NS;
          for (int i = 0; i < NS; ++i) out[i] = ys[i][l];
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
    for (int i = 0; i < NS; ++i) {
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
  if (yd.size() != 2 || yd[0] != G || yd[1] != NS)
    return ffi::Error::InvalidArgument("jaxdrill native: y0 must have shape (G, " + std::to_string(NS) + ")");
  if (ts.dimensions().size() != 1 || ts.element_count() < 1)
    return ffi::Error::InvalidArgument("jaxdrill native: ts must be a non-empty 1-D array");
  if (scalars.element_count() != N_SCALARS)
    return ffi::Error::InvalidArgument(
        "jaxdrill native: scalars must be (rtol, atol, t1, safety, factormin, factormax, exponent)");
  if (tableau.element_count() != N_TAB)
    return ffi::Error::InvalidArgument("jaxdrill native: tableau must have " + std::to_string(N_TAB) + " numbers");
  const int64_t n_save = static_cast<int64_t>(ts.element_count());
  if (ys->element_count() != static_cast<size_t>(G * n_save * NS) || y_final->element_count() != static_cast<size_t>(G * NS) ||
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
  pb.t1 = sc[2];
  pb.safety = sc[3];
  pb.factormin = sc[4];
  pb.factormax = sc[5];
  pb.exponent = sc[6];
  const double* tab = tableau.typed_data();
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 6; ++j) pb.a[i][j] = tab[i * 6 + j];
  for (int j = 0; j < 7; ++j) pb.b_err[j] = tab[36 + 7 + j];
  for (int j = 0; j < 6; ++j) pb.c[j] = tab[36 + 14 + j];
  pb.YS = ys->typed_data();
  pb.YF = y_final->typed_data();
  pb.code = code->typed_data();
  pb.nst = num_steps->typed_data();
  pb.executed = 0;
  if (G > 0) solve_group(pb);
  executed->typed_data()[0] = pb.executed;
  return ffi::Error::Success();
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

XLA_FFI_DEFINE_HANDLER_SYMBOL(JaxdrillTsit5, Tsit5Impl, JD_TSIT5_BINDING);

// The generated right-hand side at N points (for the pointwise test against the JAX field):
// params (N, N_COLS), y (N, NS), t (N,) -> dy/dt (N, NS).
static ffi::Error RhsImpl(ffi::Buffer<ffi::F64> params, ffi::Buffer<ffi::F64> y, ffi::Buffer<ffi::F64> t,
                          ffi::ResultBuffer<ffi::F64> out) {
  const int64_t n = static_cast<int64_t>(t.element_count());
  if (params.element_count() != static_cast<size_t>(n * N_COLS) || y.element_count() != static_cast<size_t>(n * NS) ||
      out->element_count() != static_cast<size_t>(n * NS))
    return ffi::Error::InvalidArgument("jaxdrill native: rhs needs params (N, " + std::to_string(N_COLS) + "), y (N, " +
                                       std::to_string(NS) + "), t (N,)");
  const double *P = params.typed_data(), *Y = y.typed_data(), *T = t.typed_data();
  double* O = out->typed_data();
  for (int64_t s = 0; s < n; s += W) {
    const int64_t m = std::min<int64_t>(W, n - s);
    vd c[N_COLS], k[JD_N_PRE], yy[NS], o[NS], tt = vd{};
    for (int q = 0; q < N_COLS; ++q) c[q] = bc(P[s * N_COLS + q]);  // unused lanes: copies of the first
    for (int i = 0; i < NS; ++i) yy[i] = bc(Y[s * NS + i]);
    for (int l = 0; l < m; ++l) {
      for (int q = 0; q < N_COLS; ++q) c[q][l] = P[(s + l) * N_COLS + q];
      for (int i = 0; i < NS; ++i) yy[i][l] = Y[(s + l) * NS + i];
      tt[l] = T[s + l];
    }
    jd_pre(c, k);
    jd_rhs(tt, yy, c, k, o);
    for (int l = 0; l < m; ++l)
      for (int i = 0; i < NS; ++i) O[(s + l) * NS + i] = o[i][l];
  }
  return ffi::Error::Success();
}
XLA_FFI_DEFINE_HANDLER_SYMBOL(JaxdrillRhs, RhsImpl,
                              ffi::Ffi::Bind()
                                  .Arg<ffi::Buffer<ffi::F64>>()
                                  .Arg<ffi::Buffer<ffi::F64>>()
                                  .Arg<ffi::Buffer<ffi::F64>>()
                                  .Ret<ffi::Buffer<ffi::F64>>());

// The kernel's transcendentals on an array (for the accuracy test): out rows sin, cos,
// atan, exp, log1p, sqrt (the ones the model uses) and the own exp, log1p of x.
static ffi::Error VmathImpl(ffi::Buffer<ffi::F64> x, ffi::ResultBuffer<ffi::F64> out) {
  const int64_t n = static_cast<int64_t>(x.element_count());
  if (out->element_count() != static_cast<size_t>(8 * n))
    return ffi::Error::InvalidArgument("jaxdrill native: vmath output must have shape (8, n)");
  const double* xp = x.typed_data();
  double* o = out->typed_data();
  for (int64_t s = 0; s < n; s += W) {
    vd v = vd{};
    const int64_t m = std::min<int64_t>(W, n - s);
    for (int l = 0; l < m; ++l) v[l] = xp[s + l];
    const vd r[8] = {vsin_own(v), vcos_own(v), vatan_own(v), vexp(v), vlog1p(v), vsqrt(v), vexp_own(v), vlog1p_own(v)};
    for (int k = 0; k < 8; ++k)
      for (int l = 0; l < m; ++l) o[k * n + s + l] = r[k][l];
  }
  return ffi::Error::Success();
}
XLA_FFI_DEFINE_HANDLER_SYMBOL(JaxdrillVmath, VmathImpl,
                              ffi::Ffi::Bind().Arg<ffi::Buffer<ffi::F64>>().Ret<ffi::Buffer<ffi::F64>>());

extern "C" const char* jaxdrill_native_info() {
#ifdef JD_LIBMVEC
  const char* math = " math=libmvec";
#else
  const char* math = " math=own";
#endif
  static const std::string s = std::string("isa=") + JD_ISA + math + " lanes=" + std::to_string(W) +
                               " columns=" + std::to_string(N_COLS) + " states=" + std::to_string(NS) +
                               " tableau=" + std::to_string(N_TAB) + " model=" + JD_MODEL_KEY;
  return s.c_str();
}
