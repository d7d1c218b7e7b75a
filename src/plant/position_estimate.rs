//! The autopilot's local position estimate as seen from a companion computer: truth plus white
//! noise, a Gauss–Markov (exponentially correlated) error and a random-walk drift, per axis, as
//! an EKF fusing flow/IMU/vision would show.

use super::vertical::{HeightError, HeightErrorParams};
use crate::geometry::{Dimension, Ned};
use crate::rng::SimRng;

/// Error model of the position estimate; all zero means perfect odometry.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PositionErrorParams {
    /// Std of the white component per axis (m).
    pub white_std_m: f64,
    /// Stationary std of the Gauss–Markov component per axis (m).
    pub markov_std_m: f64,
    /// Correlation time of the Gauss–Markov component (s).
    pub markov_tau_s: f64,
    /// Random-walk drift intensity per axis (m/√s).
    pub drift_m_per_sqrt_s: f64,
}

/// Odometry as a companion computer derives it: the change of the position estimate since the
/// previous read, plus white noise per axis projected onto the mission's dimension.
#[derive(Debug, Clone)]
pub struct Odometry {
    noise_std_m: f64,
    dimension: Dimension,
    rng: SimRng,
    previous: Option<Ned>,
}

impl Odometry {
    /// Odometry with `noise_std_m` per axis, drawing from `rng` (no draw when it is zero).
    pub fn new(noise_std_m: f64, dimension: Dimension, rng: SimRng) -> Self {
        Self {
            noise_std_m,
            dimension,
            rng,
            previous: None,
        }
    }

    /// The displacement from the previous read to `estimate`: zero (and no draw) at the first.
    pub fn displacement(&mut self, estimate: Ned) -> Ned {
        let displacement = match self.previous {
            None => Ned::zeros(),
            Some(previous) => {
                let noise = Ned::from_fn(|_, _| self.rng.normal(self.noise_std_m));
                estimate - previous + self.dimension.project(noise)
            }
        };
        self.previous = Some(estimate);
        displacement
    }
}

/// State of the estimate's slowly varying error.
#[derive(Debug, Clone)]
pub struct PositionEstimate {
    params: PositionErrorParams,
    dimension: Dimension,
    markov_m: Ned,
    drift_m: Ned,
    /// Draws of the correlated error (Gauss–Markov and drift), one set per `advance`.
    rng: SimRng,
    /// Draws of the white noise, one set per `read`. A stream of its own, so the correlated
    /// error's path depends only on the steps it is advanced by, not on how often it is read:
    /// the same seed gives the same drift to a 10 Hz and a 50 Hz controller.
    white_rng: SimRng,
    /// A barometer-like error of the height alone (3-D only), when one is modelled.
    height: Option<HeightError>,
}

impl PositionEstimate {
    /// The Gauss–Markov state starts in its stationary distribution; the drift starts at 0.
    pub fn new(params: PositionErrorParams, dimension: Dimension, mut rng: SimRng) -> Self {
        let white_rng = SimRng::seed_from(rng.next_u64());
        let markov_m = dimension.project(Ned::from_fn(|_, _| rng.normal(params.markov_std_m)));
        Self {
            params,
            dimension,
            markov_m,
            drift_m: Ned::zeros(),
            rng,
            white_rng,
            height: None,
        }
    }

    /// Adds a barometer-like height error drawing from `rng` (its own stream); nothing is
    /// added, and nothing drawn, when `params` is inactive or the mission is 2-D.
    pub fn with_height_error(mut self, params: HeightErrorParams, rng: SimRng) -> Self {
        if params.is_active() && self.dimension == Dimension::Three {
            self.height = Some(HeightError::new(params, rng));
        }
        self
    }

    /// Advances the correlated error by `dt_s` (exact discretisation of both processes).
    pub fn advance(&mut self, dt_s: f64) {
        let p = self.params;
        if p.markov_std_m > 0.0 && p.markov_tau_s > 0.0 {
            let decay = (-dt_s / p.markov_tau_s).exp();
            let innovation_std = p.markov_std_m * (1.0 - decay * decay).sqrt();
            let rng = &mut self.rng;
            let noise = Ned::from_fn(|_, _| rng.normal(innovation_std));
            self.markov_m = self.markov_m * decay + self.dimension.project(noise);
        }
        if p.drift_m_per_sqrt_s > 0.0 {
            let std = p.drift_m_per_sqrt_s * dt_s.sqrt();
            let rng = &mut self.rng;
            let noise = Ned::from_fn(|_, _| rng.normal(std));
            self.drift_m += self.dimension.project(noise);
        }
        if let Some(height) = &mut self.height {
            height.advance(dt_s);
        }
    }

    /// One reading of the estimate for the true position `truth_m` (fresh white noise).
    pub fn read(&mut self, truth_m: &Ned) -> Ned {
        let std = self.params.white_std_m;
        let rng = &mut self.white_rng;
        let white = self.dimension.project(Ned::from_fn(|_, _| rng.normal(std)));
        let mut estimate = truth_m + self.markov_m + self.drift_m + white;
        if let Some(height) = &mut self.height {
            estimate.z += height.read_m();
        }
        estimate
    }

    /// The current slowly varying error (Gauss–Markov + drift), without white noise (m).
    pub fn bias_m(&self) -> Ned {
        self.markov_m + self.drift_m
    }

    /// The Gauss–Markov part of [`Self::bias_m`] (m).
    pub fn markov_m(&self) -> Ned {
        self.markov_m
    }

    /// The random-walk drift part of [`Self::bias_m`], jumps included (m).
    pub fn drift_m(&self) -> Ned {
        self.drift_m
    }

    /// Adds a jump to the estimate (an EKF reset), for fault injection.
    pub fn jump(&mut self, offset_m: &Ned) {
        self.drift_m += offset_m;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_model_reads_truth() {
        let mut e = PositionEstimate::new(
            PositionErrorParams::default(),
            Dimension::Three,
            SimRng::seed_from(1),
        );
        e.advance(0.1);
        let truth = Ned::new(1.0, 2.0, 3.0);
        assert_eq!(e.read(&truth), truth);
    }

    #[test]
    fn gauss_markov_error_has_its_stationary_std() {
        let params = PositionErrorParams {
            markov_std_m: 0.03,
            markov_tau_s: 2.0,
            ..Default::default()
        };
        let mut samples = Vec::new();
        for seed in 0..200 {
            let mut e = PositionEstimate::new(params, Dimension::Two, SimRng::seed_from(seed));
            for _ in 0..100 {
                e.advance(0.1);
                samples.push(e.bias_m().x);
            }
        }
        let n = samples.len() as f64;
        let std = (samples.iter().map(|x| x * x).sum::<f64>() / n).sqrt();
        assert!((std - 0.03).abs() < 0.003, "{std}");
    }

    #[test]
    fn drift_grows_with_the_square_root_of_time() {
        let params = PositionErrorParams {
            drift_m_per_sqrt_s: 0.005,
            ..Default::default()
        };
        let mut finals = Vec::new();
        for seed in 0..400 {
            let mut e = PositionEstimate::new(params, Dimension::Two, SimRng::seed_from(seed));
            for _ in 0..1000 {
                e.advance(0.1); // 100 s
            }
            finals.push(e.bias_m().x);
        }
        let std = (finals.iter().map(|x| x * x).sum::<f64>() / finals.len() as f64).sqrt();
        // 0.005 m/√s · √100 s = 0.05 m
        assert!((std - 0.05).abs() < 0.006, "{std}");
    }

    #[test]
    fn the_correlated_error_does_not_depend_on_how_often_it_is_read() {
        let params = PositionErrorParams {
            white_std_m: 0.005,
            markov_std_m: 0.03,
            markov_tau_s: 2.0,
            drift_m_per_sqrt_s: 0.005,
        };
        // Advanced in the same 0.02-s steps, read every step (50 Hz) or every fifth (10 Hz).
        let mut often = PositionEstimate::new(params, Dimension::Three, SimRng::seed_from(7));
        let mut seldom = PositionEstimate::new(params, Dimension::Three, SimRng::seed_from(7));
        for step in 0..500 {
            often.read(&Ned::zeros());
            if step % 5 == 0 {
                seldom.read(&Ned::zeros());
            }
            often.advance(0.02);
            seldom.advance(0.02);
        }
        assert_ne!(often.bias_m(), Ned::zeros());
        assert_eq!(often.bias_m(), seldom.bias_m());
    }

    #[test]
    fn two_d_error_has_no_down_component() {
        let params = PositionErrorParams {
            white_std_m: 0.1,
            markov_std_m: 0.1,
            markov_tau_s: 1.0,
            drift_m_per_sqrt_s: 0.1,
        };
        let mut e = PositionEstimate::new(params, Dimension::Two, SimRng::seed_from(3));
        e.advance(1.0);
        assert_eq!(e.read(&Ned::zeros()).z, 0.0);
    }

    #[test]
    fn height_error_moves_only_the_down_axis_and_only_in_3d() {
        let height = HeightErrorParams {
            white_std_m: 0.0,
            markov_std_m: 0.5,
            markov_tau_s: 10.0,
            filter_rad_s: 0.0,
        };
        let plain = |dimension| {
            PositionEstimate::new(
                PositionErrorParams::default(),
                dimension,
                SimRng::seed_from(4),
            )
        };
        let mut three = plain(Dimension::Three).with_height_error(height, SimRng::seed_from(5));
        let mut two = plain(Dimension::Two).with_height_error(height, SimRng::seed_from(5));
        three.advance(1.0);
        two.advance(1.0);
        let read = three.read(&Ned::zeros());
        assert_eq!((read.x, read.y), (0.0, 0.0));
        assert_ne!(read.z, 0.0);
        assert_eq!(two.read(&Ned::zeros()), Ned::zeros());
    }
}
