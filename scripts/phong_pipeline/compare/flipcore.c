/* flipcore.c: the FLIP image difference evaluator as per-image features and a per-pixel combination.
 *
 * The algorithm is the published one:
 *   P. Andersson, J. Nilsson, T. Akenine-Möller, M. Oskarsson, K. Åström, M. D. Fairchild,
 *   "FLIP: A Difference Evaluator for Alternating Images", Proc. ACM Comput. Graph. Interact. Tech.
 *   (High Performance Graphics) 3(2), 2020;
 *   P. Andersson, J. Nilsson, P. Shirley, T. Akenine-Möller, "Visualizing Errors in Rendered High
 *   Dynamic Range Images", Eurographics 2021 (HDR-FLIP: exposures, tone mapping).
 * It is computed here with the float32 operations, constants and operation order of NVIDIA's
 * reference implementation (flip_evaluator 1.7), so that the error maps agree with it to the bit on
 * the same C library (phong_pipeline.compare.flip_kernel checks that before using this code).
 *
 * Per image, after the colour transform to YCxCz (opponent space, D65):
 *   - the spatial (contrast sensitivity) filters: separable Gaussians for Y and Cx, and for Cz a sum
 *     of two Gaussians, each separated into the square roots of its 2-D weights; the filtered colour
 *     goes back to linear RGB, is clamped to [0, 1], and goes to CIELab with the Hunt adjustment
 *     (a, b scaled by 0.01 L): planes 0..2 = L, a_h, b_h;
 *   - the feature filters on Y/116 + 16/116: the first and second derivatives of a Gaussian of
 *     sigma 0.5 * 0.082 * ppd (separable, Gaussian across): planes 3, 4 = |edge|, |point| magnitude.
 * Between two images (flip_combine): HyAB distance of the (L, a_h, b_h), raised to qc = 0.7 and
 * remapped to [0, 1] with cmax (the green-blue distance) and pc = 0.4, pt = 0.95; feature
 * difference (max(|dedge|, |dpoint|) / sqrt 2) ^ qf = 0.5; error = colour ^ (1 - feature).
 *
 * Borders are clamped to the edge (each row is padded once, rows are clamped by index), so the inner
 * loops are plain contiguous float32 loops that the compiler vectorises. Build with
 * -ffp-contract=off and without -ffast-math: every float operation is kept as written.
 */

#include <math.h>
#include <stdlib.h>
#include <string.h>

#ifndef FLIPCORE_QC /* colour exponent; the tests' positive control builds with another value */
#define FLIPCORE_QC 0.7f
#endif

#define PI_F 3.14159265358979f
#define QC FLIPCORE_QC
#define PC 0.4f
#define PT 0.95f
#define GW 0.082f
#define QF 0.5f
#define MAXTAPS 512

enum { KIND_LINEAR = 0, KIND_SRGB = 1, KIND_HDR = 2 };

float flip_default_ppd(void)
{
    /* 0.7 m from a 0.7 m wide display of 3840 pixels */
    const float dist = 0.7f, pixels = 3840.0f, width = 0.7f;
    return dist * (pixels / width) * (PI_F / 180.0f);
}

static int spatial_radius(float ppd)
{
    const float pi_sq = PI_F * PI_F;
    const float widest = 0.04f; /* the largest of the Gaussians' scale parameters b */
    return (int)ceilf(3.0f * sqrtf(widest / (2.0f * pi_sq)) * ppd);
}

static int feature_radius(float ppd)
{
    const float sd = 0.5f * GW * ppd;
    return (int)ceilf(3.0f * sd);
}

int flip_radius(float ppd)
{
    int a = spatial_radius(ppd), b = feature_radius(ppd);
    return a > b ? a : b;
}

/* Gaussian a * sqrt(pi / b) * exp(-pi^2 x^2 / b) and the square root of its amplitude (the CSF). */
static float csf(float x2, float a, float b, int root)
{
    const float pi_sq = PI_F * PI_F;
    const float amp = root ? sqrtf(a * sqrtf(PI_F / b)) : a * sqrtf(PI_F / b);
    return amp * expf(-pi_sq * x2 / b);
}

/* The four 1-D spatial weight sets: Y, Cx (normalised to sum 1), Cz's two parts (jointly). */
static void spatial_weights(float ppd, int r, float *wy, float *wcx, float *wz1, float *wz2)
{
    const float dx = 1.0f / ppd;
    const int n = 2 * r + 1;
    float sy = 0.0f, scx = 0.0f, sz1 = 0.0f, sz2 = 0.0f;
    for (int i = 0; i < n; i++) {
        const float p = (i - r) * dx;
        const float p2 = p * p;
        wy[i] = csf(p2, 1.0f, 0.0047f, 0);
        wcx[i] = csf(p2, 1.0f, 0.0053f, 0);
        wz1[i] = csf(p2, 34.1f, 0.04f, 1);
        wz2[i] = csf(p2, 13.5f, 0.025f, 1);
        sy += wy[i];
        scx += wcx[i];
        sz1 += wz1[i];
        sz2 += wz2[i];
    }
    const float ny = 1.0f / sy, ncx = 1.0f / scx, nz = 1.0f / sqrtf(sz1 * sz1 + sz2 * sz2);
    for (int i = 0; i < n; i++) {
        wy[i] *= ny;
        wcx[i] *= ncx;
        wz1[i] *= nz;
        wz2[i] *= nz;
    }
}

/* Gaussian (sum 1), its first and second derivatives (positive and negative lobes each sum to ±1). */
static void feature_weights(float ppd, int r, float *g, float *d1, float *d2)
{
    const float sd = 0.5f * GW * ppd;
    const int n = 2 * r + 1;
    float sg = 0.0f, d1p = 0.0f, d1n = 0.0f, d2p = 0.0f, d2n = 0.0f;
    for (int i = 0; i < n; i++) {
        const float x = (float)(i - r);
        g[i] = expf(-(x * x) / (2.0f * sd * sd));
        sg += g[i];
        d1[i] = -x * g[i];
        if (d1[i] > 0.0f) d1p += d1[i]; else d1n -= d1[i];
        d2[i] = (x * x / (sd * sd) - 1.0f) * g[i];
        if (d2[i] > 0.0f) d2p += d2[i]; else d2n -= d2[i];
    }
    for (int i = 0; i < n; i++) {
        g[i] = g[i] / sg;
        d1[i] = d1[i] / (d1[i] > 0.0f ? d1p : d1n);
        d2[i] = d2[i] / (d2[i] > 0.0f ? d2p : d2n);
    }
}

/* linear sRGB (D65) <-> XYZ, and the D65 white */
#define M11 (10135552.0f / 24577794.0f)
#define M12 (8788810.0f / 24577794.0f)
#define M13 (4435075.0f / 24577794.0f)
#define M21 (2613072.0f / 12288897.0f)
#define M22 (8788810.0f / 12288897.0f)
#define M23 (887015.0f / 12288897.0f)
#define M31 (1425312.0f / 73733382.0f)
#define M32 (8788810.0f / 73733382.0f)
#define M33 (70074185.0f / 73733382.0f)
#define WX 0.950428545f
#define WZ 1.088900371f
#define IWX 1.052156925f
#define IWZ 0.918357670f

static inline float clamp01(float v)
{
    v = v > 0.0f ? v : 0.0f;
    return v > 1.0f ? 1.0f : v;
}

static inline float srgb_decode(float s)
{
    return s <= 0.04045f ? s / 12.92f : powf((s + 0.055f) / 1.055f, 2.4f);
}

static inline float lab_f(float t)
{
    const float d = 6.0f / 29.0f, d2 = d * d, d3 = d * d2;
    const float k = 1.0f / (3.0f * d2), c = 4.0f / 29.0f;
    return t > d3 ? powf(t, 1.0f / 3.0f) : k * t + c;
}

/* one image's pixels (interleaved RGB) -> planes Y, Cx, Cz and Y normalised for the feature filters */
static void to_ycxcz(const float *restrict rgb, long n, int kind, float exposure,
                     float *restrict py, float *restrict pcx, float *restrict pcz, float *restrict pyn)
{
    /* ACES (fitted; 0.6 cancels its pre-exposure): (a x^2 + b x + c) / (d x^2 + e x + f) */
    const float ta = 0.6f * 0.6f * 2.51f, tb = 0.6f * 0.03f, tc = 0.0f;
    const float td = 0.6f * 0.6f * 2.43f, te = 0.6f * 0.59f, tf = 0.14f;
    const float m = kind == KIND_HDR ? powf(2.0f, exposure) : 1.0f;
    float *restrict lr = py, *restrict lg = pcx, *restrict lb = pcz; /* linear RGB, in place */
    if (kind == KIND_SRGB) {
        for (long i = 0; i < n; i++) {
            lr[i] = srgb_decode(rgb[3 * i]);
            lg[i] = srgb_decode(rgb[3 * i + 1]);
            lb[i] = srgb_decode(rgb[3 * i + 2]);
        }
    } else {
        for (long i = 0; i < n; i++) {
            lr[i] = rgb[3 * i];
            lg[i] = rgb[3 * i + 1];
            lb[i] = rgb[3 * i + 2];
        }
    }
    if (kind == KIND_HDR) {
        for (long i = 0; i < n; i++) {
            const float r = lr[i] * m, g = lg[i] * m, b = lb[i] * m;
            lr[i] = clamp01((r * r * ta + r * tb + tc) / (r * r * td + r * te + tf));
            lg[i] = clamp01((g * g * ta + g * tb + tc) / (g * g * td + g * te + tf));
            lb[i] = clamp01((b * b * ta + b * tb + tc) / (b * b * td + b * te + tf));
        }
    } else {
        for (long i = 0; i < n; i++) {
            lr[i] = clamp01(lr[i]);
            lg[i] = clamp01(lg[i]);
            lb[i] = clamp01(lb[i]);
        }
    }
    for (long i = 0; i < n; i++) {
        const float r = lr[i], g = lg[i], b = lb[i];
        const float x = (M11 * r + M12 * g + M13 * b) * IWX;
        const float y = (M21 * r + M22 * g + M23 * b) * 1.0f;
        const float z = (M31 * r + M32 * g + M33 * b) * IWZ;
        py[i] = 116.0f * y - 16.0f;
        pcx[i] = 500.0f * (x - y);
        pcz[i] = 200.0f * (y - z);
        pyn[i] = py[i] * (1.0f / 116.0f) + 16.0f / 116.0f;
    }
}

/* row padded by r on each side with its edge values */
static void pad_row(const float *restrict src, int w, int r, float *restrict pad)
{
    for (int i = 0; i < r; i++) {
        pad[i] = src[0];
        pad[r + w + i] = src[w - 1];
    }
    memcpy(pad + r, src, (size_t)w * sizeof(float));
}

/* The convolutions: out[x] = sum over k (in order, from 0.0f) of wt[k] * src[k][x], where src[k]
 * is a row (a vertical pass: the clamped rows) or the padded row shifted by k (a horizontal pass).
 * Each pass over the row adds four taps, in order, to the running sums held in out. */
static void conv(const float *const *src, const float *restrict wt, int taps, float *restrict out, int w)
{
    for (int x = 0; x < w; x++) out[x] = 0.0f;
    int k = 0;
    for (; k + 4 <= taps; k += 4) {
        const float c0 = wt[k], c1 = wt[k + 1], c2 = wt[k + 2], c3 = wt[k + 3];
        const float *restrict p0 = src[k], *restrict p1 = src[k + 1];
        const float *restrict p2 = src[k + 2], *restrict p3 = src[k + 3];
        for (int x = 0; x < w; x++) {
            float a = out[x];
            a += c0 * p0[x];
            a += c1 * p1[x];
            a += c2 * p2[x];
            a += c3 * p3[x];
            out[x] = a;
        }
    }
    for (; k < taps; k++) {
        const float c = wt[k];
        const float *restrict p = src[k];
        for (int x = 0; x < w; x++) out[x] += c * p[x];
    }
}

/* the ring's rows y - r .. y + r of one plane, clamped to the image's rows 0 .. h - 1 */
static void ring_rows(const float **src, float *ringbuf, int plane, int ring, int w, int h, int y, int r)
{
    for (int k = 0; k <= 2 * r; k++) {
        int yy = y + k - r;
        yy = yy < 0 ? 0 : (yy > h - 1 ? h - 1 : yy);
        src[k] = ringbuf + ((size_t)plane * ring + (size_t)(yy % ring)) * w;
    }
}

/* FLIP's per-image features of an h x w interleaved RGB image: 5 planes of h*w floats at out
 * (L, a_h, b_h, edge, point). kind: 0 linear RGB in [0, 1] (clamped), 1 sRGB (decoded, clamped),
 * 2 HDR linear RGB at the given exposure (x 2^exposure, ACES, clamped). 0 on success.
 * Rows go through the horizontal filters once, into a ring of the last 2R + 1 rows (R the larger
 * radius) that the vertical filters read. */
int flip_features(const float *rgb, int h, int w, int kind, float exposure, float ppd, float *out)
{
    if (h <= 0 || w <= 0) return 0;
    const int rs = spatial_radius(ppd), rf = feature_radius(ppd);
    const int ts = 2 * rs + 1, tf = 2 * rf + 1;
    if (ts > MAXTAPS || tf > MAXTAPS) return -2;
    float wy[MAXTAPS], wcx[MAXTAPS], wz1[MAXTAPS], wz2[MAXTAPS], g[MAXTAPS], d1[MAXTAPS], d2[MAXTAPS];
    spatial_weights(ppd, rs, wy, wcx, wz1, wz2);
    feature_weights(ppd, rf, g, d1, d2);
    const float *const wsp[4] = {wy, wcx, wz1, wz2};

    const int rmax = rs > rf ? rs : rf, ring = 2 * rmax + 1;
    const size_t n = (size_t)h * w;
    /* the ring: 7 planes (x-filtered Y Cx Cz1 Cz2, then d1 d2 g of Y/116); rows: the converted
     * Y Cx Cz Yn, 4 vertical spatial sums, 4 vertical feature sums, and the padded row (w + 2R) */
    float *buf = malloc((7 * (size_t)ring * w + 13 * (size_t)w + 2 * (size_t)rmax) * sizeof(float));
    if (!buf) return -1;
    float *rg = buf, *cy = rg + 7 * (size_t)ring * w, *ccx = cy + w, *ccz = ccx + w, *cyn = ccz + w;
    float *sp[4] = {cyn + w, cyn + 2 * w, cyn + 3 * w, cyn + 4 * w};
    float *dx = cyn + 5 * w, *dxx = dx + w, *dy = dxx + w, *dyy = dy + w, *pad = dyy + w;
    const float *src[MAXTAPS];
    float *oL = out, *oa = out + n, *ob = out + 2 * n, *oe = out + 3 * n, *op = out + 4 * n;
#define RING(plane, row) (rg + ((size_t)(plane) * ring + (size_t)((row) % ring)) * w)

    int next = 0; /* the next row to filter horizontally */
    for (int y = 0; y < h; y++) {
        const int last = y + rmax < h - 1 ? y + rmax : h - 1;
        for (; next <= last; next++) { /* horizontal passes */
            to_ycxcz(rgb + 3 * (size_t)next * w, w, kind, exposure, cy, ccx, ccz, cyn);
            for (int k = 0; k < ts; k++) src[k] = pad + k;
            pad_row(cy, w, rs, pad);
            conv(src, wy, ts, RING(0, next), w);
            pad_row(ccx, w, rs, pad);
            conv(src, wcx, ts, RING(1, next), w);
            pad_row(ccz, w, rs, pad);
            conv(src, wz1, ts, RING(2, next), w);
            conv(src, wz2, ts, RING(3, next), w);
            pad_row(cyn, w, rf, pad);
            for (int k = 0; k < tf; k++) src[k] = pad + k;
            conv(src, d1, tf, RING(4, next), w);
            conv(src, d2, tf, RING(5, next), w);
            conv(src, g, tf, RING(6, next), w);
        }
        const size_t o = (size_t)y * w;
        for (int p = 0; p < 4; p++) { /* vertical spatial passes */
            ring_rows(src, rg, p, ring, w, h, y, rs);
            conv(src, wsp[p], ts, sp[p], w);
        }
        /* filtered YCxCz -> XYZ -> linear RGB, clamped -> XYZ / white (into sp[0..2]) */
        for (int x = 0; x < w; x++) {
            const float yy = (sp[0][x] + 16.0f) / 116.0f;
            const float cx = sp[1][x] / 500.0f, cz = (sp[2][x] + sp[3][x]) / 200.0f;
            const float X = (yy + cx) * WX, Y = yy * 1.0f, Z = (yy - cz) * WZ;
            const float r = clamp01(3.241003275f * X + -1.537398934f * Y + -0.498615861f * Z);
            const float gg = clamp01(-0.969224334f * X + 1.875930071f * Y + 0.041554224f * Z);
            const float b = clamp01(0.055639423f * X + -0.204011202f * Y + 1.057148933f * Z);
            sp[0][x] = (M11 * r + M12 * gg + M13 * b) * IWX;
            sp[1][x] = (M21 * r + M22 * gg + M23 * b) * 1.0f;
            sp[2][x] = (M31 * r + M32 * gg + M33 * b) * IWZ;
        }
        for (int x = 0; x < w; x++) { /* the cube roots: library calls */
            sp[0][x] = lab_f(sp[0][x]);
            sp[1][x] = lab_f(sp[1][x]);
            sp[2][x] = lab_f(sp[2][x]);
        }
        for (int x = 0; x < w; x++) { /* CIELab with the Hunt adjustment */
            const float L = 116.0f * sp[1][x] - 16.0f;
            oL[o + x] = L;
            oa[o + x] = 0.01f * L * (500.0f * (sp[0][x] - sp[1][x]));
            ob[o + x] = 0.01f * L * (200.0f * (sp[1][x] - sp[2][x]));
        }
        /* vertical feature passes: the Gaussian across d/dx and d2/dx2; d/dy, d2/dy2 of the Gaussian */
        ring_rows(src, rg, 4, ring, w, h, y, rf);
        conv(src, g, tf, dx, w);
        ring_rows(src, rg, 5, ring, w, h, y, rf);
        conv(src, g, tf, dxx, w);
        ring_rows(src, rg, 6, ring, w, h, y, rf);
        conv(src, d1, tf, dy, w);
        conv(src, d2, tf, dyy, w);
        for (int x = 0; x < w; x++) {
            oe[o + x] = sqrtf(dx[x] * dx[x] + dy[x] * dy[x]);
            op[o + x] = sqrtf(dxx[x] * dxx[x] + dyy[x] * dyy[x]);
        }
    }
#undef RING
    free(buf);
    return 0;
}

/* the largest HyAB distance of FLIP's colour space (green to blue), raised to qc */
static float flip_cmax(void)
{
    float L[2], A[2], B[2];
    for (int i = 0; i < 2; i++) {
        const float g = i == 0 ? 1.0f : 0.0f, b = 1.0f - g;
        const float fx = lab_f((M12 * g + M13 * b) * IWX);
        const float fy = lab_f((M22 * g + M23 * b) * 1.0f);
        const float fz = lab_f((M32 * g + M33 * b) * IWZ);
        L[i] = 116.0f * fy - 16.0f;
        A[i] = 0.01f * L[i] * (500.0f * (fx - fy));
        B[i] = 0.01f * L[i] * (200.0f * (fy - fz));
    }
    const float da = A[0] - A[1], db = B[0] - B[1];
    return powf(fabsf(L[0] - L[1]) + sqrtf(da * da + db * db), QC);
}

/* FLIP's error map between two images' features over an h x w window. Each feature array is 5
 * planes; plane p of row y, column x is at base + p * plane + y * row + x (in floats), so windows
 * of full-frame feature buffers need no copy. accumulate: 0 writes the error, 1 keeps the larger
 * of the error and what out holds (HDR-FLIP's maximum over exposures; NaN never replaces). */
void flip_combine(const float *fr, long rplane, long rrow, const float *ft, long tplane, long trow,
                  float *out, long orow, int h, int w, int accumulate)
{
    enum { CHUNK = 256 };
    const float cmax = flip_cmax(), pccmax = PC * cmax;
    const float below = PT / pccmax, nf = 1.0f / sqrtf(2.0f);
    float c[CHUNK], f[CHUNK];
    for (int y = 0; y < h; y++) {
        for (int x0 = 0; x0 < w; x0 += CHUNK) {
            const int m = w - x0 < CHUNK ? w - x0 : CHUNK;
            const float *rL = fr + y * rrow + x0, *ra = rL + rplane, *rb = ra + rplane, *re = rb + rplane;
            const float *rp = re + rplane;
            const float *tL = ft + y * trow + x0, *ta = tL + tplane, *tb = ta + tplane, *te = tb + tplane;
            const float *tp = te + tplane;
            float *o = out + y * orow + x0;
            for (int x = 0; x < m; x++) {
                const float da = ra[x] - ta[x], db = rb[x] - tb[x];
                c[x] = fabsf(rL[x] - tL[x]) + sqrtf(da * da + db * db); /* HyAB */
                const float de = fabsf(re[x] - te[x]), dp = fabsf(rp[x] - tp[x]);
                f[x] = nf * (de > dp ? de : dp);
            }
            for (int x = 0; x < m; x++) {
                c[x] = powf(c[x], QC);
                f[x] = powf(f[x], QF);
            }
            for (int x = 0; x < m; x++) {
                const float v = c[x];
                c[x] = v < pccmax ? v * below : PT + ((v - pccmax) / (cmax - pccmax)) * (1.0f - PT);
                f[x] = 1.0f - f[x];
            }
            for (int x = 0; x < m; x++) c[x] = powf(c[x], f[x]);
            if (accumulate) {
                for (int x = 0; x < m; x++) o[x] = c[x] > o[x] ? c[x] : o[x];
            } else {
                for (int x = 0; x < m; x++) o[x] = c[x];
            }
        }
    }
}
