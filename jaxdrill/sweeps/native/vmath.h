// Vector types and float64 vector math of the native sweep kernel (kernel.cc): W lanes as
// GCC vector extensions, masked selects, sqrt and fma through the native intrinsics, the
// kernel's own sin/cos/atan/exp/log1p (range reduction + Taylor polynomials, no calls), and
// glibc's libmvec exp/log1p/pow through its documented x86_64 vector ABI where it is there
// (build.py passes -DJD_NO_LIBMVEC where the compiler finds no libmvec, and on CPUs without
// AVX2: then the own exp/log1p and pow = exp(y log x) serve). No -ffast-math.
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

#if defined(JD_SYM1) && !defined(JD_NO_LIBMVEC)
#define JD_LIBMVEC 1
#endif
#ifdef JD_SYM1
static_assert(W % NATIVE == 0, "JD_LANES must be a multiple of the native vector width");
#define JD_VNATIVE1(fname, expr)                                        \
  JD_INLINE vd fname(vd x) {                                        \
    nat p[W / NATIVE];                                                  \
    std::memcpy(p, &x, sizeof x);                                       \
    for (int i = 0; i < W / NATIVE; ++i) p[i] = expr(p[i]);             \
    vd r;                                                               \
    std::memcpy(&r, p, sizeof r);                                       \
    return r;                                                           \
  }
JD_VNATIVE1(vsqrt, JD_SQRT)
#else
#define JD_ISA "scalar"
JD_INLINE vd vsqrt(vd x) {
  vd r;
  for (int i = 0; i < W; ++i) r[i] = std::sqrt(x[i]);
  return r;
}
#endif
#ifdef JD_LIBMVEC
extern "C" {
nat JD_SYM1(exp)(nat);
nat JD_SYM1(log1p)(nat);
nat JD_SYM2(pow)(nat, nat);
}
JD_VNATIVE1(vexp, JD_SYM1(exp))
JD_VNATIVE1(vlog1p, JD_SYM1(log1p))
JD_INLINE vd vpow(vd x, vd y) {
  nat p[W / NATIVE], q[W / NATIVE];
  std::memcpy(p, &x, sizeof x);
  std::memcpy(q, &y, sizeof y);
  for (int i = 0; i < W / NATIVE; ++i) p[i] = JD_SYM2(pow)(p[i], q[i]);
  vd r;
  std::memcpy(&r, p, sizeof r);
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


// exp(x): x = k ln2 + r, |r| <= ln2/2 (k = round(x / ln2), ln2 in two parts), e^r by its Taylor
// series to r^13 (truncation < 1e-17 relative), times 2^k built in the exponent bits, in two
// factors so that k from -1075 to 1024 (subnormal results, overflow to inf) needs no branch.
JD_INLINE vd vexp_own(vd x) {
  const vd xc = vmin(vmax(x, bc(-746.0)), bc(710.0));
  const vd k = vround(xc * 1.4426950408889634);
  const vd r = vfma(-k, bc(1.4286068203094172e-06), vfma(-k, bc(0.6931457519531250), xc));
  vd p = bc(1.0 / 6227020800.0);  // 1/13!
  const double inv_fact[13] = {1.0 / 479001600.0, 1.0 / 39916800.0, 1.0 / 3628800.0, 1.0 / 362880.0,
                               1.0 / 40320.0, 1.0 / 5040.0, 1.0 / 720.0, 1.0 / 120.0, 1.0 / 24.0,
                               1.0 / 6.0, 0.5, 1.0, 1.0};
  for (double cf : inv_fact) p = vfma(p, r, bc(cf));
  typedef long long vi __attribute__((vector_size(W * 8)));
  const vi ki = __builtin_convertvector(k, vi);
  const vi k1 = ki >> 1, k2 = ki - k1;
  vd s1, s2;
  const vi b1 = (k1 + 1023) << 52, b2 = (k2 + 1023) << 52;
  std::memcpy(&s1, &b1, sizeof s1);
  std::memcpy(&s2, &b2, sizeof s2);
  const vd out = p * s1 * s2;
  return sel(x != x, x, out);  // NaN stays NaN
}

// log1p(x): u = 1 + x = 2^k m with m in [sqrt(1/2), sqrt(2)); the rounding of u is put back as
// c = (x - (u - 1)) / u (or (1 - (u - x)) / u where k > 0); log(m) = 2 atanh(s), s = f/(2 + f),
// f = m - 1, |s| <= 0.172, by its series to s^25. Then k ln2 (two parts) + log(m) + c.
JD_INLINE vd vlog1p_own(vd x) {
  typedef long long vi __attribute__((vector_size(W * 8)));
  const vd u = 1.0 + x;
  vi ub;
  std::memcpy(&ub, &u, sizeof ub);
  vi e = ((ub >> 52) & 0x7ff) - 1023;
  const vi mb = (ub & 0x000fffffffffffffLL) | 0x3ff0000000000000LL;
  vd m;
  std::memcpy(&m, &mb, sizeof m);
  const vl big = m > 1.4142135623730951;
  m = sel(big, m * 0.5, m);
  e = e + (big & 1);
  const vd k = __builtin_convertvector(e, vd);
  const vd c = sel(k > 0.0, 1.0 - (u - x), x - (u - 1.0)) / u;
  const vd f = m - 1.0;
  const vd sv = f / (2.0 + f);
  const vd z = sv * sv;
  vd q = bc(1.0 / 25.0);
  const double odd[12] = {1.0 / 23.0, 1.0 / 21.0, 1.0 / 19.0, 1.0 / 17.0, 1.0 / 15.0, 1.0 / 13.0,
                          1.0 / 11.0, 1.0 / 9.0, 1.0 / 7.0, 1.0 / 5.0, 1.0 / 3.0, 1.0};
  for (double cf : odd) q = vfma(q, z, bc(cf));
  const vd logm = 2.0 * sv * q;
  vd out = vfma(k, bc(0.6931457519531250), logm + vfma(k, bc(1.4286068203094172e-06), c));
  out = sel(u == 0.0, bc(-INFINITY), out);
  out = sel((u < 0.0) | (x != x), bc(NAN), out);
  return sel(u == INFINITY, u, out);
}

#ifndef JD_LIBMVEC
JD_INLINE vd vexp(vd x) { return vexp_own(x); }
JD_INLINE vd vlog1p(vd x) { return vlog1p_own(x); }
// The step-size factor's pow (x > 0: 1/error): exp(y log x), log x = log1p(x - 1) near 1 and
// by the exponent split elsewhere (vlog1p_own takes x - 1 exactly for x in [0.5, 2]).
JD_INLINE vd vpow(vd x, vd y) { return vexp_own(y * vlog1p_own(x - 1.0)); }
#endif
