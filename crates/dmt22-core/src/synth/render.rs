//! Signal events from a rendered scene: a textured bench, a hand (an ellipse), the forearm
//! (a capsule from the hand to the edge of the view) and an object (a rotated rectangle),
//! anti-aliased over one pixel. Each pixel keeps a reference log intensity; when the scene's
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
    /// Linear intensities: bench (mean; textured +-35 %), hand, object.
    pub bench: f32,
    pub hand: f32,
    pub object: f32,
    pub seed: u64,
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
}

impl PartialEq for Shapes {
    fn eq(&self, other: &Self) -> bool {
        self.raw == other.raw
    }
}

impl Shapes {
    fn new(raw: [f32; SHAPE_PARAMS]) -> Shapes {
        Shapes { raw, hand_sc: raw[4].sin_cos(), obj_sc: raw[14].sin_cos() }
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

/// The bench's texture: smooth, static, in 0.65..1.35 of the mean.
fn bench_texture(width: usize, height: usize, rng: &mut Rng) -> Vec<f32> {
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
            out[y * width + x] = 1.0 + 0.35 * v / waves.len() as f32;
        }
    }
    out
}

/// Render `shapes` (`steps x SHAPE_PARAMS`, row-major) into signal events starting at `t0_us`.
/// Deterministic for a seed. Errors on a shape array that is not a whole number of steps.
pub fn render(shapes: &[f32], t0_us: i64, config: &RenderConfig) -> Result<Labelled> {
    crate::limits::check_sensor(u64::from(config.width), u64::from(config.height), "")?;
    if !shapes.len().is_multiple_of(SHAPE_PARAMS) || config.step_us <= 0 || config.threshold <= 0.0 {
        return Err(Error::InvalidConfig {
            name: "scene",
            reason: format!(
                "need steps x {SHAPE_PARAMS} shape parameters (got {}), step_us > 0, threshold > 0",
                shapes.len()
            ),
        });
    }
    let (w, h) = (config.width as usize, config.height as usize);
    let mut rng = Rng::new(config.seed);
    let texture = bench_texture(w, h, &mut rng);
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
                if !(cur.band_hits(prev, cx, cy, tile_r) || prev.band_hits(cur, cx, cy, tile_r)) {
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
}
