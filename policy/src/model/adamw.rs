//! AdamW whose state a checkpoint keeps, so that a resumed run goes on exactly where the one
//! cut short stopped. candle's `AdamW` keeps its moments private; this one makes the same
//! update, operation for operation (a test holds the two to the same bits), and can write its
//! moments and step count into a [`TensorFile`] and take them back.

use candle_core::{Result, Tensor, Var, backprop::GradStore};
use candle_nn::ParamsAdamW;

use crate::rt::weights::{self, TensorFile};

/// The metadata key of the optimiser's step count in a checkpoint.
const STEPS_KEY: &str = "adamw.steps";
const FIRST: &str = "adamw.first_moment.";
const SECOND: &str = "adamw.second_moment.";

/// One parameter and its moments.
#[derive(Debug)]
struct Learning {
    name: String,
    var: Var,
    first: Var,
    second: Var,
}

/// AdamW with decoupled weight decay over named parameters.
#[derive(Debug)]
pub struct AdamW {
    params: Vec<Learning>,
    steps: u64,
    settings: ParamsAdamW,
}

impl AdamW {
    /// Fresh moments for each of `vars`.
    pub fn new(vars: Vec<(String, Var)>, settings: ParamsAdamW) -> Result<Self> {
        let params = vars
            .into_iter()
            .map(|(name, var)| {
                let zeros = || Var::zeros(var.shape(), var.dtype(), var.device());
                Ok(Learning {
                    first: zeros()?,
                    second: zeros()?,
                    name,
                    var,
                })
            })
            .collect::<Result<_>>()?;
        Ok(Self {
            params,
            steps: 0,
            settings,
        })
    }

    /// The learning rate from the next step on.
    pub fn set_learning_rate(&mut self, rate: f64) {
        self.settings.lr = rate;
    }

    /// Back-propagates `loss` and takes one step.
    pub fn backward_step(&mut self, loss: &Tensor) -> Result<()> {
        let grads = loss.backward()?;
        self.step_summed(std::slice::from_ref(&grads))
    }

    /// Takes one step along the sum of `grads`, added in their order: the gradients of a
    /// window's shares of lanes. One store is taken as it is.
    pub fn step_summed(&mut self, grads: &[GradStore]) -> Result<()> {
        self.steps += 1;
        let ParamsAdamW {
            lr,
            beta1,
            beta2,
            eps,
            weight_decay,
        } = self.settings;
        let t = self.steps as i32;
        let scale_m = 1f64 / (1f64 - beta1.powi(t));
        let scale_v = 1f64 / (1f64 - beta2.powi(t));
        for p in &self.params {
            let mut each = grads.iter().filter_map(|g| g.get(&p.var));
            let Some(first) = each.next() else {
                continue;
            };
            let summed = each.try_fold(first.clone(), |sum, g| sum + g)?;
            let g = &summed;
            let next_m = ((p.first.as_tensor() * beta1)? + (g * (1.0 - beta1))?)?;
            let next_v = ((p.second.as_tensor() * beta2)? + (g.sqr()? * (1.0 - beta2))?)?;
            let m_hat = (&next_m * scale_m)?;
            let v_hat = (&next_v * scale_v)?;
            let decayed = (p.var.as_tensor() * (1f64 - lr * weight_decay))?;
            let adjusted = (m_hat / (v_hat.sqrt()? + eps)?)?;
            let next = (decayed - (adjusted * lr)?)?;
            p.first.set(&next_m)?;
            p.second.set(&next_v)?;
            p.var.set(&next)?;
        }
        Ok(())
    }

    /// Adds the moments and the step count to `file`.
    pub fn write_state(&self, file: &mut TensorFile) -> Result<()> {
        for p in &self.params {
            for (prefix, moment) in [(FIRST, &p.first), (SECOND, &p.second)] {
                let t = moment.as_tensor();
                file.insert(
                    &format!("{prefix}{}", p.name),
                    t.dims(),
                    t.flatten_all()?.to_vec1::<f32>()?,
                );
            }
        }
        file.metadata
            .insert(STEPS_KEY.to_owned(), self.steps.to_string());
        Ok(())
    }

    /// Takes the moments and the step count [`AdamW::write_state`] put in `file`. `false`
    /// (and fresh moments kept) where `file` has none, as checkpoints written before they
    /// were kept; fails naming the parameter where it has some but not this one's.
    pub fn read_state(&mut self, file: &TensorFile) -> Result<bool> {
        let Some(steps) = file.metadata.get(STEPS_KEY) else {
            return Ok(false);
        };
        let steps = steps.parse().map_err(|e| {
            candle_core::Error::Msg(format!("{STEPS_KEY} = {steps:?} is not a count: {e}"))
        })?;
        // All found before any is taken, so a file that fails leaves the state as it was.
        let mut found = Vec::with_capacity(2 * self.params.len());
        for p in &self.params {
            for (prefix, moment) in [(FIRST, &p.first), (SECOND, &p.second)] {
                let name = format!("{prefix}{}", p.name);
                let t = file
                    .get_shaped(&name, p.var.dims())
                    .map_err(|e| candle_core::Error::Msg(e.to_string()))?;
                found.push((moment, t));
            }
        }
        for (moment, t) in found {
            set_stored(moment, t)?;
        }
        self.steps = steps;
        Ok(true)
    }
}

/// Sets `var` to the values of `stored`, whose shape the caller has checked is its own.
pub(super) fn set_stored(var: &Var, stored: &weights::Tensor) -> Result<()> {
    var.set(&Tensor::from_slice(
        &stored.values,
        stored.shape.as_slice(),
        var.device(),
    )?)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use candle_core::{DType, Device};
    use candle_nn::Optimizer;

    use super::*;

    /// A small least-squares fit: two parameters, one without a gradient on some steps.
    fn problem() -> (Var, Var, Tensor, Tensor) {
        let d = &Device::Cpu;
        let w = Var::from_slice(&[0.3f32, -0.2, 0.5, 0.1, -0.4, 0.2], (2, 3), d).unwrap();
        let b = Var::from_slice(&[0.05f32, -0.05], 2, d).unwrap();
        let x = Tensor::from_slice(&[1.0f32, 2.0, -1.0, 0.5, -0.5, 1.5], (2, 3), d).unwrap();
        let y = Tensor::from_slice(&[0.7f32, -0.3], 2, d).unwrap();
        (w, b, x, y)
    }

    fn loss(w: &Var, b: &Var, x: &Tensor, y: &Tensor, with_bias: bool) -> Tensor {
        let out = (w.as_tensor() * x).unwrap().sum(1).unwrap();
        let out = if with_bias {
            (out + b.as_tensor()).unwrap()
        } else {
            out
        };
        (out - y).unwrap().sqr().unwrap().sum_all().unwrap()
    }

    fn settings() -> ParamsAdamW {
        ParamsAdamW {
            lr: 0.01,
            weight_decay: 0.1,
            ..ParamsAdamW::default()
        }
    }

    fn values(v: &Var) -> Vec<f32> {
        v.as_tensor().flatten_all().unwrap().to_vec1().unwrap()
    }

    #[test]
    fn it_steps_to_the_same_bits_as_candle_s_adamw() {
        let (w1, b1, x, y) = problem();
        let (w2, b2, _, _) = problem();
        let mut ours = AdamW::new(
            vec![("w".into(), w1.clone()), ("b".into(), b1.clone())],
            settings(),
        )
        .unwrap();
        let mut theirs = candle_nn::AdamW::new(vec![w2.clone(), b2.clone()], settings()).unwrap();
        for step in 0..12 {
            let with_bias = step % 3 != 0;
            if step == 6 {
                ours.set_learning_rate(0.004);
                theirs.set_learning_rate(0.004);
            }
            ours.backward_step(&loss(&w1, &b1, &x, &y, with_bias))
                .unwrap();
            theirs
                .backward_step(&loss(&w2, &b2, &x, &y, with_bias))
                .unwrap();
        }
        assert_eq!(values(&w1), values(&w2));
        assert_eq!(values(&b1), values(&b2));
        assert_ne!(values(&w1), values(&problem().0), "it learned");
    }

    #[test]
    fn restored_state_continues_as_if_never_stopped() {
        let run = |cut: Option<usize>| -> Vec<f32> {
            let (w, b, x, y) = problem();
            let vars = || vec![("w".to_owned(), w.clone()), ("b".to_owned(), b.clone())];
            let mut opt = AdamW::new(vars(), settings()).unwrap();
            for step in 0..10 {
                if cut == Some(step) {
                    let mut file = TensorFile::default();
                    opt.write_state(&mut file).unwrap();
                    opt = AdamW::new(vars(), settings()).unwrap();
                    assert!(opt.read_state(&file).unwrap());
                }
                opt.backward_step(&loss(&w, &b, &x, &y, true)).unwrap();
            }
            [values(&w), values(&b)].concat()
        };
        let through = run(None);
        assert_eq!(run(Some(4)), through);
        // Fresh moments at the cut part the runs: what the state carries matters.
        let (w, b, x, y) = problem();
        let vars = || vec![("w".to_owned(), w.clone()), ("b".to_owned(), b.clone())];
        let mut opt = AdamW::new(vars(), settings()).unwrap();
        for step in 0..10 {
            if step == 4 {
                opt = AdamW::new(vars(), settings()).unwrap();
            }
            opt.backward_step(&loss(&w, &b, &x, &y, true)).unwrap();
        }
        assert_ne!([values(&w), values(&b)].concat(), through);
    }

    #[test]
    fn a_file_without_state_keeps_fresh_moments_and_one_missing_a_moment_is_named() {
        let d = &Device::Cpu;
        let w = Var::zeros((2, 2), DType::F32, d).unwrap();
        let mut opt = AdamW::new(vec![("w".into(), w.clone())], settings()).unwrap();
        assert!(!opt.read_state(&TensorFile::default()).unwrap());
        let mut file = TensorFile::default();
        file.metadata.insert(STEPS_KEY.into(), "3".into());
        file.insert("adamw.first_moment.w", &[2, 2], vec![0.0; 4]);
        let err = opt.read_state(&file).unwrap_err().to_string();
        assert!(err.contains("adamw.second_moment.w"), "{err}");
        file.metadata.insert(STEPS_KEY.into(), "three".into());
        let err = opt.read_state(&file).unwrap_err().to_string();
        assert!(
            err.contains("adamw.steps") && err.contains("three"),
            "{err}"
        );
    }
}
