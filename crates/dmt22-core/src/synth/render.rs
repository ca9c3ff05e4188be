//! Signal events from a rendered scene: a textured bench, a hand (an ellipse, or with
//! [`RenderConfig::fingers`] a palm with four fingers and a thumb), the forearm (a capsule from
//! the hand to the edge of the view) and an object (a rotated rectangle), anti-aliased over one
//! pixel. The hand and forearm are flat-coloured unless `skin_texture` or `shading` is set:
//! then a texture that moves with them and a darkening toward their edges make motion fire
//! across them, not only on their outline. Each pixel keeps a reference log intensity; when the scene's
//! log intensity moves from it by the pixel's contrast threshold (which varies from pixel to
//! pixel), the pixel fires, ON for an increase and OFF for a decrease, one event per threshold
//! crossed, spread over the step, subject to a refractory period. A brighter hand on a darker
//! bench gives ON events on its leading edge and OFF on its trailing edge.
//!
//! Work is done only where a shape that moved could change the image: 8 x 8 tiles crossed by
//! the outline band of a moved shape at the previous or the current step.

use super::rng::Rng;
use super::{Labelled, Origin};
use crate::error::{Error, Result};

/// Parameters per step, in this order: hand centre x, y (px), semi-axes a, b (px), angle (rad);
/// forearm from (x0, y0) to (x1, y1) (px) with half width (px); object centre x, y (px), half
/// sizes (px), angle (rad), present (0 or 1).
pub const SHAPE_PARAMS: usize = 16;

/// How the scene turns into events.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderConfig {
    pub width: u16,
    pub height: u16,
    /// Time of one step of the choreography (us).
    pub step_us: i64,
    /// Mean contrast threshold (log intensity).
    pub threshold: f32,
    /// Relative pixel-to-pixel spread of the threshold (standard deviation).
    pub threshold_sigma: f32,
    /// Refractory period of a pixel (us).
    pub refractory_us: i64,
    /// Linear intensities: bench (mean; textured +-`bench_texture`), hand, object.
    pub bench: f32,
    pub hand: f32,
    pub object: f32,
    pub seed: u64,
    /// Relative amplitude of the bench's static texture (0.35: +-35 %).
    pub bench_texture: f32,
    /// Draw four fingers and a thumb ahead of the palm (pointing away from the forearm).
    pub fingers: bool,
    /// Relative amplitude of the texture carried by the hand and forearm (0: flat).
    pub skin_texture: f32,
    /// Darkening of the hand and forearm toward their edges (0: flat; 0.4: 40 % at the rim).
    pub shading: f32,
    /// Linear intensity of the forearm (sleeve or skin); only used with a detailed hand.
    pub arm: f32,
}

impl RenderConfig {
    /// Whether the hand is more than the flat ellipse of the default corpus.
    fn detailed(&self) -> bool {
        self.fingers || self.skin_texture != 0.0 || self.shading != 0.0 || self.arm != self.hand
    }
}

impl Default for RenderConfig {
    fn default() -> Self {
        Self {
            width: 240,
            height: 180,
            step_us: 1000,
            threshold: 0.25,
            threshold_sigma: 0.12,
            refractory_us: 200,
            bench: 80.0,
            hand: 190.0,
            object: 35.0,
            seed: 0,
            bench_texture: 0.35,
            fingers: false,
            skin_texture: 0.0,
            shading: 0.0,
            arm: 190.0,
        }
    }
}

const TILE: usize = 8;

/// One step's shapes, with the sines and cosines of their angles computed once.
#[derive(Clone, Copy)]
struct Shapes {
    raw: [f32; SHAPE_PARAMS],
    hand_sc: (f32, f32),
    obj_sc: (f32, f32),
    /// +1 when the fingers point along the palm's major axis (away from the forearm), else -1.
    finger_sign: f32,
    /// Unit vector from the forearm's far end to the hand, and the forearm's length.
    arm_dir: (f32, f32, f32),
}

impl PartialEq for Shapes {
    fn eq(&self, other: &Self) -> bool {
        self.raw == other.raw
    }
}

impl Shapes {
    fn new(raw: [f32; SHAPE_PARAMS]) -> Shapes {
        let hand_sc = raw[4].sin_cos();
        let (vx, vy) = (raw[5] - raw[7], raw[6] - raw[8]);
        let len = (vx * vx + vy * vy).sqrt();
        let arm_dir = if len > 0.0 { (vx / len, vy / len, len) } else { (1.0, 0.0, 0.0) };
        let finger_sign = if hand_sc.1 * vx + hand_sc.0 * vy >= 0.0 { 1.0 } else { -1.0 };
        Shapes { raw, hand_sc, obj_sc: raw[14].sin_cos(), finger_sign, arm_dir }
    }

    /// The pixel (px, py) in the palm's frame: (along the fingers, across) in px.
    #[inline]
    fn hand_local(&self, px: f32, py: f32) -> (f32, f32) {
        let (sn, cs) = self.hand_sc;
        let (dx, dy) = (px - self.raw[0], py - self.raw[1]);
        (self.finger_sign * (dx * cs + dy * sn), -dx * sn + dy * cs)
    }

    /// Signed distance (px) to the palm with its fingers and thumb, from palm-frame (u, v);
    /// far from the hand, a lower bound of it (enough to tell the pixel is not covered).
    #[inline]
    fn fingered_sdf(&self, u: f32, v: f32) -> f32 {
        let (a, b) = (self.raw[2].max(0.5), self.raw[3].max(0.5));
        // the palm, fingers and thumb lie within 1.8 (a + b) of the palm's centre
        let reach = 1.8 * (a + b);
        let r = (u * u + v * v).sqrt();
        if r > reach + 4.0 {
            return r - reach;
        }
        let palm = ((u / a).powi(2) + (v / b).powi(2)).sqrt() - 1.0;
        let mut d = palm * a.min(b);
        for (k, len) in FINGERS.iter().enumerate() {
            let across = (k as f32 - 1.5) * 0.45 * b;
            let f = capsule_sdf(u, v, 0.55 * a, across, (0.55 + len) * a, 1.1 * across, 0.17 * b);
            d = d.min(f);
        }
        d.min(capsule_sdf(u, v, 0.05 * a, 0.75 * b, 0.6 * a, 1.45 * b, 0.22 * b))
    }

    #[inline]
    fn hand_sdf(&self, px: f32, py: f32) -> f32 {
        let s = &self.raw;
        ellipse_sdf(px - s[0], py - s[1], s[2], s[3], self.hand_sc)
    }

    #[inline]
    fn arm_sdf(&self, px: f32, py: f32) -> f32 {
        let s = &self.raw;
        capsule_sdf(px, py, s[5], s[6], s[7], s[8], s[9])
    }

    #[inline]
    fn obj_sdf(&self, px: f32, py: f32) -> f32 {
        let s = &self.raw;
        rect_sdf(px - s[10], py - s[11], s[12], s[13], self.obj_sc)
    }

    /// Coverage (0..1) of the hand and forearm, and of the object, at pixel centre (px, py).
    #[inline]
    fn coverage(&self, px: f32, py: f32) -> (f32, f32) {
        let cov_hand = (0.5 - self.hand_sdf(px, py).min(self.arm_sdf(px, py))).clamp(0.0, 1.0);
        let cov_obj = if self.raw[15] > 0.5 { (0.5 - self.obj_sdf(px, py)).clamp(0.0, 1.0) } else { 0.0 };
        (cov_hand, cov_obj)
    }

    /// Whether a tile (centre cx, cy; radius r) can change between `self` and `other` with a
    /// detailed hand: the hand's and forearm's whole area moves (their texture with them).
    fn detailed_hits(&self, other: &Shapes, cx: f32, cy: f32, r: f32, fingers: bool) -> bool {
        let (s, o) = (&self.raw, &other.raw);
        let band = r + 1.5;
        let moved = |range: std::ops::Range<usize>| s[range.clone()] != o[range];
        let hand = if fingers {
            let (u, v) = self.hand_local(cx, cy);
            self.fingered_sdf(u, v)
        } else {
            self.hand_sdf(cx, cy)
        };
        ((moved(0..5) || moved(7..9)) && hand <= band)
            || (moved(5..10) && self.arm_sdf(cx, cy) <= band)
            || (moved(10..16) && s[15] > 0.5 && self.obj_sdf(cx, cy).abs() <= band)
    }

    /// Whether a tile (centre cx, cy; radius r) meets the outline band of the shapes that differ
    /// between `self` and `other`. The distances grow by at most 1 per pixel, so a pixel whose
    /// coverage can change (|distance| < 0.5) lies in a tile whose centre is within r + 0.5.
    fn band_hits(&self, other: &Shapes, cx: f32, cy: f32, r: f32) -> bool {
        let (s, o) = (&self.raw, &other.raw);
        let band = r + 1.5;
        let moved = |range: std::ops::Range<usize>| s[range.clone()] != o[range];
        (moved(0..5) && self.hand_sdf(cx, cy).abs() <= band)
            || (moved(5..10) && self.arm_sdf(cx, cy).abs() <= band)
            || (moved(10..16) && s[15] > 0.5 && self.obj_sdf(cx, cy).abs() <= band)
    }
}

/// Approximate signed distance (px) to an ellipse with semi-axes a, b at angle (sin, cos);
/// its gradient is at most 1 per pixel.
#[inline]
fn ellipse_sdf(dx: f32, dy: f32, a: f32, b: f32, (sn, cs): (f32, f32)) -> f32 {
    let u = (dx * cs + dy * sn) / a.max(0.5);
    let v = (-dx * sn + dy * cs) / b.max(0.5);
    ((u * u + v * v).sqrt() - 1.0) * a.min(b).max(0.5)
}

/// Signed distance (px) to a segment thickened by `half_width`.
#[inline]
fn capsule_sdf(px: f32, py: f32, x0: f32, y0: f32, x1: f32, y1: f32, half_width: f32) -> f32 {
    let (vx, vy) = (x1 - x0, y1 - y0);
    let len2 = vx * vx + vy * vy;
    let h = if len2 > 0.0 { (((px - x0) * vx + (py - y0) * vy) / len2).clamp(0.0, 1.0) } else { 0.0 };
    let (dx, dy) = (px - x0 - h * vx, py - y0 - h * vy);
    (dx * dx + dy * dy).sqrt() - half_width
}

/// Signed distance (px, the box norm) to a rectangle of half sizes hw, hh at angle (sin, cos).
#[inline]
fn rect_sdf(dx: f32, dy: f32, hw: f32, hh: f32, (sn, cs): (f32, f32)) -> f32 {
    let lx = (dx * cs + dy * sn).abs() - hw;
    let ly = (-dx * sn + dy * cs).abs() - hh;
    lx.max(ly)
}

/// Finger lengths (in semi-major axes of the palm), index to little finger.
const FINGERS: [f32; 4] = [0.8, 0.95, 0.88, 0.68];

/// Size of the skin texture's periodic table (px along, px across).
const SKIN_U: usize = 256;
const SKIN_V: usize = 64;

/// The skin's texture: a periodic table of mean 0 and values in -1..1, mixing waves of
/// 3-16 px along (creases, knuckles, a sleeve's weave), sampled bilinearly.
fn skin_table(rng: &mut Rng) -> Vec<f32> {
    let tau = std::f32::consts::TAU;
    let waves: Vec<(f32, f32, f32)> = (0..8)
        .map(|_| {
            // whole cycles over the table, so it wraps without a seam
            let ku = (16 + rng.below(64)) as f32 * tau / SKIN_U as f32;
            let kv = rng.below(16) as f32 * tau / SKIN_V as f32;
            let kv = if rng.below(2) == 1 { kv } else { -kv };
            (ku, kv, rng.uniform() as f32 * tau)
        })
        .collect();
    let mut out = vec![0.0; SKIN_U * SKIN_V];
    for v in 0..SKIN_V {
        for u in 0..SKIN_U {
            let s: f32 = waves.iter().map(|(ku, kv, ph)| (ku * u as f32 + kv * v as f32 + ph).sin()).sum();
            out[v * SKIN_U + u] = s / waves.len() as f32 * 2.0;
        }
    }
    for x in &mut out {
        *x = x.clamp(-1.0, 1.0);
    }
    out
}

/// Sample the skin table at (u, v) px, wrapping, bilinearly.
#[inline]
fn skin_at(table: &[f32], u: f32, v: f32) -> f32 {
    let (fu, fv) = (u.floor(), v.floor());
    let (du, dv) = (u - fu, v - fv);
    let iu = (fu as i64).rem_euclid(SKIN_U as i64) as usize;
    let iv = (fv as i64).rem_euclid(SKIN_V as i64) as usize;
    let (iu1, iv1) = ((iu + 1) % SKIN_U, (iv + 1) % SKIN_V);
    let at = |a: usize, b: usize| table[b * SKIN_U + a];
    let top = at(iu, iv) + (at(iu1, iv) - at(iu, iv)) * du;
    let bottom = at(iu, iv1) + (at(iu1, iv1) - at(iu, iv1)) * du;
    top + (bottom - top) * dv
}

/// The bench's texture: smooth, static, in (1 -+ amplitude) of the mean.
fn bench_texture(width: usize, height: usize, amplitude: f32, rng: &mut Rng) -> Vec<f32> {
    let waves: Vec<(f32, f32, f32)> = (0..6)
        .map(|_| {
            let angle = rng.uniform() as f32 * std::f32::consts::TAU;
            let freq = (0.02 + 0.08 * rng.uniform()) as f32;
            (angle.cos() * freq, angle.sin() * freq, rng.uniform() as f32 * std::f32::consts::TAU)
        })
        .collect();
    let mut out = vec![0.0; width * height];
    for y in 0..height {
        for x in 0..width {
            let v: f32 = waves.iter().map(|(fx, fy, ph)| (fx * x as f32 + fy * y as f32 + ph).sin()).sum();
            out[y * width + x] = 1.0 + amplitude * v / waves.len() as f32;
        }
    }
    out
}

/// Render `shapes` (`steps x SHAPE_PARAMS`, row-major) into signal events starting at `t0_us`.
/// Deterministic for a seed. Errors on a shape array that is not a whole number of steps.
pub fn render(shapes: &[f32], t0_us: i64, config: &RenderConfig) -> Result<Labelled> {
    crate::limits::check_sensor(u64::from(config.width), u64::from(config.height), "")?;
    let looks = [config.bench_texture, config.skin_texture, config.shading];
    let intensities = [config.bench, config.hand, config.object, config.arm];
    if !shapes.len().is_multiple_of(SHAPE_PARAMS)
        || config.step_us <= 0
        || config.threshold.is_nan()
        || config.threshold <= 0.0
        || looks.iter().any(|v| !(0.0..1.0).contains(v))
        || intensities.iter().any(|v| !v.is_finite() || *v <= 0.0)
    {
        return Err(Error::InvalidConfig {
            name: "scene",
            reason: format!(
                "need steps x {SHAPE_PARAMS} shape parameters (got {}), step_us > 0, threshold > 0, \
                 bench_texture, skin_texture and shading in 0..1, intensities > 0",
                shapes.len()
            ),
        });
    }
    let (w, h) = (config.width as usize, config.height as usize);
    let mut rng = Rng::new(config.seed);
    let texture = bench_texture(w, h, config.bench_texture, &mut rng);
    let thresholds: Vec<f32> = (0..w * h)
        .map(|_| {
            let c = config.threshold * (1.0 + config.threshold_sigma * rng.normal() as f32);
            c.clamp(0.3 * config.threshold, 3.0 * config.threshold)
        })
        .collect();
    let steps: Vec<Shapes> =
        shapes.chunks_exact(SHAPE_PARAMS).map(|c| Shapes::new(c.try_into().expect("a chunk"))).collect();
    let mut out = Labelled::default();
    let Some(first) = steps.first() else { return Ok(out) };
    let log_bench: Vec<f32> = texture.iter().map(|v| (config.bench * v).ln()).collect();
    let log_hand = config.hand.ln();
    // Most pixels are wholly outside or wholly under the hand: no logarithm for those.
    let log_at = |s: &Shapes, x: usize, y: usize| -> f32 {
        let (ch, co) = s.coverage(x as f32 + 0.5, y as f32 + 0.5);
        if ch >= 1.0 {
            return log_hand;
        }
        if ch <= 0.0 && co <= 0.0 {
            return log_bench[y * w + x];
        }
        let bench = config.bench * texture[y * w + x];
        let i = bench + (config.object - bench) * co;
        (i + (config.hand - i) * ch).ln()
    };
    // A detailed hand: its own texture (drawn from a second stream, so the default corpus's
    // draws are unchanged), shading toward the rim, a forearm of its own intensity.
    let detailed = config.detailed();
    let skin =
        if detailed { skin_table(&mut Rng::new(config.seed ^ 0x005E_ED5C_1E0F_4A4D)) } else { Vec::new() };
    let detailed_at = |s: &Shapes, x: usize, y: usize| -> f32 {
        let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
        let (u, v) = s.hand_local(px, py);
        let (a, b) = (s.raw[2].max(0.5), s.raw[3].max(0.5));
        let hand_d = if config.fingers { s.fingered_sdf(u, v) } else { s.hand_sdf(px, py) };
        let arm_d = s.arm_sdf(px, py);
        let (cov_hand, cov_arm) = ((0.5 - hand_d).clamp(0.0, 1.0), (0.5 - arm_d).clamp(0.0, 1.0));
        let cov_obj = if s.raw[15] > 0.5 { (0.5 - s.obj_sdf(px, py)).clamp(0.0, 1.0) } else { 0.0 };
        let mut i = config.bench * texture[y * w + x];
        i += (config.object - i) * cov_obj;
        if cov_arm > 0.0 {
            // forearm frame: along from its far end, across from its axis
            let (dx, dy, _) = s.arm_dir;
            let (rx, ry) = (px - s.raw[7], py - s.raw[8]);
            let (along, across) = (rx * dx + ry * dy, -rx * dy + ry * dx);
            let rim = (across / s.raw[9].max(0.5)).clamp(-1.0, 1.0);
            let shade = 1.0 - config.shading * rim * rim;
            let arm = config.arm * shade * (1.0 + config.skin_texture * skin_at(&skin, along, across + 32.0));
            i += (arm - i) * cov_arm;
        }
        if cov_hand > 0.0 {
            let r2 = ((u / a).powi(2) + (v / b).powi(2)).min(1.0);
            let shade = 1.0 - config.shading * r2;
            let hand = config.hand * shade * (1.0 + config.skin_texture * skin_at(&skin, u + 128.0, v));
            i += (hand - i) * cov_hand;
        }
        i.max(1e-3).ln()
    };
    let log_at = |s: &Shapes, x: usize, y: usize| -> f32 {
        if detailed { detailed_at(s, x, y) } else { log_at(s, x, y) }
    };
    let mut reference: Vec<f32> = (0..w * h).map(|p| log_at(first, p % w, p / w)).collect();
    let mut last_fire = vec![i64::MIN / 2; w * h];
    let (tiles_x, tiles_y) = (w.div_ceil(TILE), h.div_ceil(TILE));
    let tile_r = TILE as f32 * std::f32::consts::FRAC_1_SQRT_2;
    let mut fired: Vec<(i64, u16, u16, bool)> = Vec::new();
    for k in 1..steps.len() {
        let (prev, cur) = (&steps[k - 1], &steps[k]);
        if prev == cur {
            continue;
        }
        let t_prev = t0_us + (k as i64 - 1) * config.step_us;
        fired.clear();
        for ty in 0..tiles_y {
            for tx in 0..tiles_x {
                let cx = (tx * TILE) as f32 + TILE as f32 / 2.0;
                let cy = (ty * TILE) as f32 + TILE as f32 / 2.0;
                let hit = if detailed {
                    cur.detailed_hits(prev, cx, cy, tile_r, config.fingers)
                        || prev.detailed_hits(cur, cx, cy, tile_r, config.fingers)
                } else {
                    cur.band_hits(prev, cx, cy, tile_r) || prev.band_hits(cur, cx, cy, tile_r)
                };
                if !hit {
                    continue;
                }
                for y in ty * TILE..((ty + 1) * TILE).min(h) {
                    for x in tx * TILE..((tx + 1) * TILE).min(w) {
                        let p = y * w + x;
                        let d = log_at(cur, x, y) - reference[p];
                        let c = thresholds[p];
                        if d.abs() < c {
                            continue;
                        }
                        let n = ((d.abs() / c) as usize).min(8);
                        let on = d > 0.0;
                        for j in 0..n {
                            let frac = (j as f64 + 0.5 + 0.5 * (rng.uniform() - 0.5)) / n as f64;
                            let t = t_prev + 1 + (frac * (config.step_us - 1) as f64) as i64;
                            if t - last_fire[p] >= config.refractory_us {
                                fired.push((t, x as u16, y as u16, on));
                                last_fire[p] = t;
                            }
                        }
                        reference[p] += if on { n as f32 * c } else { -(n as f32) * c };
                    }
                }
            }
        }
        fired.sort_unstable_by_key(|e| e.0);
        for &(t, x, y, on) in &fired {
            out.push(x, y, t, on, Origin::Signal);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn still(cx: f32) -> [f32; SHAPE_PARAMS] {
        [cx, 90.0, 18.0, 13.0, 0.3, cx, 90.0, 240.0, 180.0, 9.0, 60.0, 60.0, 8.0, 5.0, 0.0, 1.0]
    }

    #[test]
    fn a_still_scene_gives_no_events_and_motion_gives_both_polarities() {
        let mut shapes = Vec::new();
        for _ in 0..50 {
            shapes.extend(still(100.0));
        }
        let c = RenderConfig::default();
        assert!(render(&shapes, 0, &c).unwrap().events.is_empty());
        let mut moving = Vec::new();
        for k in 0..200 {
            moving.extend(still(80.0 + 0.3 * k as f32));
        }
        let out = render(&moving, 1000, &c).unwrap();
        let n = out.events.len();
        assert!(n > 2000, "{n} events");
        let on = out.events.p.iter().filter(|&&p| p).count();
        assert!(on > n / 5 && on < 4 * n / 5, "{on} ON of {n}");
        assert!(out.events.t.windows(2).all(|w| w[0] <= w[1]));
        assert!(out.events.t[0] > 1000);
        // the events lie near the moving shapes, never at the far corner
        assert!(out.events.x.iter().zip(&out.events.y).all(|(&x, &y)| !(x < 20 && y > 160)));
        assert_eq!(render(&moving, 1000, &c).unwrap(), out, "deterministic");
    }

    #[test]
    fn a_detailed_hand_fires_across_its_area_and_a_flat_one_on_its_outline() {
        // the hand (no object) slides right by 0.3 px per step, its forearm with it
        let mut moving = Vec::new();
        for k in 0..200 {
            let mut s = still(80.0 + 0.3 * k as f32);
            s[15] = 0.0;
            moving.extend(s);
        }
        let flat = render(&moving, 0, &RenderConfig::default()).unwrap();
        let detailed =
            RenderConfig { fingers: true, skin_texture: 0.3, shading: 0.3, arm: 150.0, ..Default::default() };
        let rich = render(&moving, 0, &detailed).unwrap();
        assert_eq!(render(&moving, 0, &detailed).unwrap(), rich, "deterministic");
        // events deep inside the palm (more than 4 px from its outline) at the step they fire
        let inside = |l: &Labelled| {
            (0..l.events.len())
                .filter(|&i| {
                    let k = (l.events.t[i] / 1000) as usize;
                    let s = Shapes::new(moving[k * SHAPE_PARAMS..(k + 1) * SHAPE_PARAMS].try_into().unwrap());
                    s.hand_sdf(f32::from(l.events.x[i]) + 0.5, f32::from(l.events.y[i]) + 0.5) < -4.0
                })
                .count()
        };
        let (deep_flat, deep_rich) = (inside(&flat), inside(&rich));
        let (n_flat, n_rich) = (flat.events.len(), rich.events.len());
        assert!(deep_flat * 20 < n_flat, "flat: {deep_flat} of {n_flat}");
        assert!(
            deep_rich * 10 > n_rich && deep_rich > 5 * deep_flat,
            "{deep_rich} of {n_rich}, flat {deep_flat}"
        );
        assert!(rich.events.len() > flat.events.len());
        // the bench's texture amplitude and the looks are checked
        assert!(render(&moving, 0, &RenderConfig { shading: 1.5, ..Default::default() }).is_err());
        assert!(render(&moving, 0, &RenderConfig { arm: f32::NAN, ..Default::default() }).is_err());
    }
}
