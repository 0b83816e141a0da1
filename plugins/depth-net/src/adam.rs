//! Adam (Kingma and Ba), with its moments exposed so a checkpoint can save
//! and restore them (candle-nn's AdamW keeps its state private, so a resumed
//! run would restart the moment estimates from zero).

use candle_core::backprop::GradStore;
use candle_core::{Result, Tensor, Var};
use candle_nn::VarMap;
use std::collections::HashMap;

/// Adam's hyper-parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f64,
    /// First-moment decay.
    pub beta1: f64,
    /// Second-moment decay.
    pub beta2: f64,
    /// Denominator guard.
    pub eps: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        AdamConfig {
            lr: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }
}

/// One variable's optimiser state.
struct Slot {
    name: String,
    var: Var,
    m: Tensor,
    v: Tensor,
}

/// The optimiser over every variable of a [`VarMap`] (variables that get no
/// gradient, such as batch-norm running statistics, are left alone).
pub struct Adam {
    config: AdamConfig,
    step: u64,
    slots: Vec<Slot>,
}

/// Prefix of the first-moment tensors in a checkpoint.
pub const M_PREFIX: &str = "adam.m.";
/// Prefix of the second-moment tensors in a checkpoint.
pub const V_PREFIX: &str = "adam.v.";
/// Name of the step counter in a checkpoint (f32: exact up to 2^24 steps).
pub const STEP: &str = "adam.step";

impl Adam {
    /// An optimiser with zero moments over `varmap`'s variables, in name
    /// order.
    pub fn new(varmap: &VarMap, config: AdamConfig) -> Result<Adam> {
        let data = varmap
            .data()
            .lock()
            .map_err(|_| candle_core::Error::Msg("the var map's lock was poisoned".into()))?;
        let mut names: Vec<&String> = data.keys().collect();
        names.sort();
        let slots = names
            .into_iter()
            .map(|name| {
                let var = data[name].clone();
                Ok(Slot {
                    name: name.clone(),
                    m: var.zeros_like()?,
                    v: var.zeros_like()?,
                    var,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Adam {
            config,
            step: 0,
            slots,
        })
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// One update from the gradients of a backward pass.
    pub fn step(&mut self, grads: &GradStore) -> Result<()> {
        self.step += 1;
        let c = self.config;
        let t = self.step as i32;
        let corr1 = 1.0 - c.beta1.powi(t);
        let corr2 = 1.0 - c.beta2.powi(t);
        for s in &mut self.slots {
            let Some(g) = grads.get(s.var.as_tensor()) else {
                continue;
            };
            // Detached: a gradient computed from a variable records its op,
            // and moments built on it would keep every step's graph (and
            // its activations) alive.
            let g = g.detach();
            s.m = ((&s.m * c.beta1)? + (&g * (1.0 - c.beta1))?)?.detach();
            s.v = ((&s.v * c.beta2)? + (g.sqr()? * (1.0 - c.beta2))?)?.detach();
            let m_hat = (&s.m / corr1)?;
            let v_hat = (&s.v / corr2)?;
            let delta = (m_hat / (v_hat.sqrt()? + c.eps)?)?;
            let next = s.var.as_tensor().detach().sub(&(delta * c.lr)?)?;
            s.var.set(&next)?;
        }
        Ok(())
    }

    /// The state as named tensors, for a checkpoint.
    pub fn state(&self) -> Result<Vec<(String, Tensor)>> {
        let mut out = vec![(
            STEP.to_string(),
            Tensor::new(&[self.step as f32], &candle_core::Device::Cpu)?,
        )];
        for s in &self.slots {
            out.push((format!("{M_PREFIX}{}", s.name), s.m.clone()));
            out.push((format!("{V_PREFIX}{}", s.name), s.v.clone()));
        }
        Ok(out)
    }

    /// Restores the state saved by [`Adam::state`]; every variable's moments
    /// must be present with matching shapes.
    pub fn restore(
        &mut self,
        tensors: &HashMap<String, Tensor>,
    ) -> std::result::Result<(), String> {
        let step = tensors
            .get(STEP)
            .ok_or_else(|| format!("no `{STEP}`"))?
            .flatten_all()
            .and_then(|t| t.to_vec1::<f32>())
            .map_err(|e| e.to_string())?;
        let [step] = step[..] else {
            return Err(format!("`{STEP}` needs 1 value"));
        };
        for s in &mut self.slots {
            for (prefix, dst) in [(M_PREFIX, &mut s.m), (V_PREFIX, &mut s.v)] {
                let name = format!("{prefix}{}", s.name);
                let t = tensors.get(&name).ok_or_else(|| format!("no `{name}`"))?;
                if t.dims() != s.var.dims() {
                    return Err(format!(
                        "`{name}` is {:?}, the variable {:?}",
                        t.dims(),
                        s.var.dims()
                    ));
                }
                *dst = t.clone();
            }
        }
        self.step = step as u64;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};

    #[test]
    fn adam_minimises_a_quadratic_and_its_state_round_trips() {
        let varmap = VarMap::new();
        let vb = candle_nn::VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
        let x = vb
            .get_with_hints(2, "x", candle_nn::Init::Const(3.0))
            .unwrap();
        let mut opt = Adam::new(
            &varmap,
            AdamConfig {
                lr: 0.1,
                ..AdamConfig::default()
            },
        )
        .unwrap();
        let target = Tensor::new(&[1.0f32, -2.0], &Device::Cpu).unwrap();
        for _ in 0..300 {
            let l = (&x - &target).unwrap().sqr().unwrap().sum_all().unwrap();
            opt.step(&l.backward().unwrap()).unwrap();
        }
        let got = x.to_vec1::<f32>().unwrap();
        assert!(
            (got[0] - 1.0).abs() < 1e-2 && (got[1] + 2.0).abs() < 1e-2,
            "{got:?}"
        );
        let state: HashMap<String, Tensor> = opt.state().unwrap().into_iter().collect();
        let mut fresh = Adam::new(&varmap, AdamConfig::default()).unwrap();
        fresh.restore(&state).unwrap();
        assert_eq!(fresh.steps(), 300);
        assert!(
            fresh
                .restore(&HashMap::new())
                .unwrap_err()
                .contains("adam.step")
        );
    }
}
