// Vector types and float64 vector math of the native sweep kernel (kernel.cc): W lanes as
// GCC vector extensions, masked selects, sqrt and fma through the native intrinsics, the
// kernel's own sin/cos/atan (range reduction + Taylor polynomials, no calls), and glibc's
// libmvec exp/log1p/pow through its documented x86_64 vector ABI. No -ffast-math.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>
#if defined(__AVX512F__) || defined(__AVX2__)
#include <immintrin.h>
#endif


#define JD_INLINE static inline __attribute__((always_inline))
// Lanes per kernel vector: build.py passes -DJD_LANES (sweep(lanes=...), default one native
// vector); the default below is the same rule, for a compile by hand.
#ifndef JD_LANES  // one native vector (4 doubles with AVX2, 8 with AVX-512)
#if defined(__AVX512F__)
#define JD_LANES 8
#else
#define JD_LANES 4
#endif
#endif
constexpr int W = JD_LANES;  // lanes per vector of the kernel
typedef double vd __attribute__((vector_size(W * 8)));
typedef long long vl __attribute__((vector_size(W * 8)));

// ---------------------------------------------------------------------------------------
// Vector math: W lanes as W/NATIVE native vectors.
// ---------------------------------------------------------------------------------------
#if defined(__AVX512F__)
#define JD_ISA "avx512"
constexpr int NATIVE = 8;
typedef __m512d nat;
#define JD_SYM1(n) _ZGVeN8v_##n
#define JD_SYM2(n) _ZGVeN8vv_##n
#define JD_SQRT _mm512_sqrt_pd
#elif defined(__AVX2__)
#define JD_ISA "avx2"
constexpr int NATIVE = 4;
typedef __m256d nat;
#define JD_SYM1(n) _ZGVdN4v_##n
#define JD_SYM2(n) _ZGVdN4vv_##n
#define JD_SQRT _mm256_sqrt_pd
#endif

#ifdef JD_SYM1
static_assert(W % NATIVE == 0, "JD_LANES must be a multiple of the native vector width");
extern "C" {
nat JD_SYM1(exp)(nat);
nat JD_SYM1(log1p)(nat);
nat JD_SYM2(pow)(nat, nat);
}
#define JD_VMATH1(fname, expr)                                          \
  JD_INLINE vd fname(vd x) {                                        \
    nat p[W / NATIVE];                                                  \
    std::memcpy(p, &x, sizeof x);                                       \
    for (int i = 0; i < W / NATIVE; ++i) p[i] = expr(p[i]);             \
    vd r;                                                               \
    std::memcpy(&r, p, sizeof r);                                       \
    return r;                                                           \
  }
JD_VMATH1(vexp, JD_SYM1(exp))
JD_VMATH1(vlog1p, JD_SYM1(log1p))
JD_VMATH1(vsqrt, JD_SQRT)
JD_INLINE vd vpow(vd x, vd y) {
  nat p[W / NATIVE], q[W / NATIVE];
  std::memcpy(p, &x, sizeof x);
  std::memcpy(q, &y, sizeof y);
  for (int i = 0; i < W / NATIVE; ++i) p[i] = JD_SYM2(pow)(p[i], q[i]);
  vd r;
  std::memcpy(&r, p, sizeof r);
  return r;
}
#else
#define JD_ISA "scalar"
#define JD_SMATH1(fname, f)                          \
  JD_INLINE vd fname(vd x) {                     \
    vd r;                                            \
    for (int i = 0; i < W; ++i) r[i] = f(x[i]);      \
    return r;                                        \
  }
JD_SMATH1(vexp, std::exp)
JD_SMATH1(vlog1p, std::log1p)
JD_SMATH1(vsqrt, std::sqrt)
JD_INLINE vd vpow(vd x, vd y) {
  vd r;
  for (int i = 0; i < W; ++i) r[i] = std::pow(x[i], y[i]);
  return r;
}
#endif

JD_INLINE vd bc(double s) { return vd{} + s; }

// a * b + c with one rounding (the exactness of the sin/cos range reduction relies on it).
JD_INLINE vd vfma(vd a, vd b, vd c) {
#if defined(JD_SYM1) && defined(__FMA__)
  nat pa[W / NATIVE], pb[W / NATIVE], pc[W / NATIVE];
  std::memcpy(pa, &a, sizeof a);
  std::memcpy(pb, &b, sizeof b);
  std::memcpy(pc, &c, sizeof c);
#if defined(__AVX512F__)
  for (int i = 0; i < W / NATIVE; ++i) pa[i] = _mm512_fmadd_pd(pa[i], pb[i], pc[i]);
#else
  for (int i = 0; i < W / NATIVE; ++i) pa[i] = _mm256_fmadd_pd(pa[i], pb[i], pc[i]);
#endif
  vd r;
  std::memcpy(&r, pa, sizeof r);
  return r;
#else
  vd r;
  for (int i = 0; i < W; ++i) r[i] = std::fma(a[i], b[i], c[i]);
  return r;
#endif
}
JD_INLINE vd sel(vl m, vd a, vd b) { return m ? a : b; }
JD_INLINE vd vabs(vd a) { return sel(a < 0.0, -a, a); }
JD_INLINE vd vmax(vd a, vd b) { return sel(a > b, a, b); }
JD_INLINE vd vmin(vd a, vd b) { return sel(a < b, a, b); }
JD_INLINE vl vfinite(vd a) { return (a - a) == 0.0; }  // false for NaN and +-inf
JD_INLINE bool any(vl m) {
#if defined(__AVX2__) && JD_LANES == 4
  return _mm256_movemask_pd((__m256d)m) != 0;
#else
  for (int i = 0; i < W; ++i)
    if (m[i]) return true;
  return false;
#endif
}

// ---------------------------------------------------------------------------------------
// Own inline float64 sin/cos/atan (no calls, so nothing is spilled around them): range
// reduction and Taylor polynomials, coefficients (-1)^n/(2n+1)!, (-1)^n/(2n)!, (-1)^n/(2n+1)
// rounded to double. Accuracy against numpy: tests/test_native_engine.py (bound stated there).
// ---------------------------------------------------------------------------------------
JD_INLINE vd vround(vd x) {  // round to nearest (even) for |x| < 2^51
  const double magic = 6755399441055744.0;  // 1.5 * 2^52
  return (x + magic) - magic;
}

// sin(x), cos(x) for |x| < 2^50: x = k pi/2 + r with |r| <= pi/4 (Cody-Waite, three-part
// pi/2 with fused multiply-adds: the first step is exact), then the quadrant of k.
JD_INLINE void vsincos(vd x, vd& s_out, vd& c_out) {
  // k = round(x 2/pi) by the 1.5 2^52 shift; its low mantissa bits are k's low bits.
  const vd shifted = x * 0.6366197723675814 + 6755399441055744.0;
  const vd k = shifted - 6755399441055744.0;
  vd r = vfma(-k, bc(1.5707963267948966), x);
  r = vfma(-k, bc(6.123233995736766e-17), r);
  r = vfma(-k, bc(-1.4973849048591698e-33), r);
  const vd r2 = r * r;
  vd ps = bc(2.8114572543455206e-15);
  ps = ps * r2 + -7.647163731819816e-13;
  ps = ps * r2 + 1.6059043836821613e-10;
  ps = ps * r2 + -2.505210838544172e-08;
  ps = ps * r2 + 2.7557319223985893e-06;
  ps = ps * r2 + -0.0001984126984126984;
  ps = ps * r2 + 0.008333333333333333;
  ps = ps * r2 + -0.16666666666666666;
  const vd sr = r + r * r2 * ps;
  vd pc = bc(4.779477332387385e-14);
  pc = pc * r2 + -1.1470745597729725e-11;
  pc = pc * r2 + 2.08767569878681e-09;
  pc = pc * r2 + -2.755731922398589e-07;
  pc = pc * r2 + 2.48015873015873e-05;
  pc = pc * r2 + -0.001388888888888889;
  pc = pc * r2 + 0.041666666666666664;
  pc = pc * r2 + -0.5;
  const vd cr = 1.0 + r2 * pc;
  const vl q = (vl)shifted;  // bit pattern: only the two lowest bits are used
  const vl swap = (q & 1) != 0;
  const vd s = sel(swap, cr, sr), c = sel(swap, sr, cr);
  s_out = sel((q & 2) != 0, -s, s);
  c_out = sel(((q + 1) & 2) != 0, -c, c);
}
JD_INLINE vd vsin_own(vd x) {
  vd s, c;
  vsincos(x, s, c);
  return s;
}
JD_INLINE vd vcos_own(vd x) {
  vd s, c;
  vsincos(x, s, c);
  return c;
}

// atan(x) on |x|: t = |x| (or 1/|x| where |x| > 1, then pi/2 - atan(t)) lies in [0, 1];
// around the nearest a = j/4, atan(t) = atan(a) + atan(u), u = (t - a)/(1 + t a), |u| <= 1/8,
// Taylor to u^17. Where |x| > 1, u = (1 - |x| a)/(|x| + a): one division either way.
JD_INLINE vd vatan_own(vd x) {
  const vd a = vabs(x);
  const vl big = a > 1.0;
  // j = round(4 t) for t = |x| <= 1; for |x| > 1 the same thresholds on t = 1/|x|, as |x| < 1/t
  const vd j_small = vround(a * 4.0);
  const vd j_big = sel(a <= 1.0 / 0.875, bc(4.0),
                       sel(a <= 1.6, bc(3.0), sel(a <= 1.0 / 0.375, bc(2.0), sel(a <= 8.0, bc(1.0), vd{}))));
  const vd j = sel(big, j_big, j_small);
  const vd aj = j * 0.25;
  const vd num = sel(big, sel(j == 0.0, bc(1.0), vfma(-a, aj, bc(1.0))), a - aj);  // |x| = inf: u = 0
  const vd den = sel(big, a + aj, vfma(a, aj, bc(1.0)));
  const vd u = num / den;
  const vd u2 = u * u;
  vd p = bc(0.058823529411764705);
  p = p * u2 + -0.06666666666666667;
  p = p * u2 + 0.07692307692307693;
  p = p * u2 + -0.09090909090909091;
  p = p * u2 + 0.1111111111111111;
  p = p * u2 + -0.14285714285714285;
  p = p * u2 + 0.2;
  p = p * u2 + -0.3333333333333333;
  const vd base = sel(j == 1.0, bc(0.24497866312686414),
                      sel(j == 2.0, bc(0.4636476090008061),
                          sel(j == 3.0, bc(0.6435011087932844), sel(j == 4.0, bc(0.7853981633974483), vd{}))));
  vd r = base + (u + u * u2 * p);
  r = sel(big, 1.5707963267948966 - r, r);
  return sel(x < 0.0, -r, r);
}

