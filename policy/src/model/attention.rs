//! The HCM high level's cross-modal block: instruction tokens as queries attending to a
//! visual grid, post-LayerNorm (as the reference code's `nn.TransformerDecoderLayer`
//! without self-attention), multi-head, with a feed-forward layer and dropout.

use candle_core::{D, DType, Device, Result, Tensor};
use candle_nn::{LayerNorm, Linear, Module, VarBuilder, layer_norm, linear};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// Dropout from the trainer's own seeded stream (candle's CPU generator cannot be seeded, and
/// training must repeat bit for bit). `None` is inference: nothing is dropped.
#[derive(Debug)]
pub struct Dropout<'a> {
    pub rate: f32,
    pub rng: Option<&'a mut ChaCha8Rng>,
}

impl Dropout<'_> {
    /// No dropout: inference and validation.
    pub fn off() -> Dropout<'static> {
        Dropout {
            rate: 0.0,
            rng: None,
        }
    }

    /// `x` with each value zeroed at the rate and the rest scaled to keep the mean.
    pub fn apply(&mut self, x: &Tensor) -> Result<Tensor> {
        let Some(rng) = self.rng.as_deref_mut() else {
            return Ok(x.clone());
        };
        if self.rate <= 0.0 {
            return Ok(x.clone());
        }
        let keep = 1.0 - self.rate;
        let mask: Vec<f32> = (0..x.elem_count())
            .map(|_| {
                if rng.random::<f32>() < keep {
                    1.0 / keep
                } else {
                    0.0
                }
            })
            .collect();
        x.mul(&Tensor::from_vec(mask, x.dims(), x.device())?)
    }
}

/// Sinusoidal position code `[length, width]` (Vaswani et al.).
pub fn position_code(length: usize, width: usize, device: &Device) -> Result<Tensor> {
    let mut values = vec![0f32; length * width];
    for pos in 0..length {
        for i in 0..width {
            let rate = 10_000f64.powf((2 * (i / 2)) as f64 / width as f64);
            let angle = pos as f64 / rate;
            values[pos * width + i] = if i % 2 == 0 {
                angle.sin() as f32
            } else {
                angle.cos() as f32
            };
        }
    }
    Tensor::from_vec(values, (length, width), device)
}

/// Queries attending to keys, then a feed-forward layer; LayerNorm after each residual.
#[derive(Debug, Clone)]
pub struct CrossAttentionBlock {
    heads: usize,
    query: Linear,
    key: Linear,
    value: Linear,
    out: Linear,
    norm_attention: LayerNorm,
    ff_in: Linear,
    ff_out: Linear,
    norm_ff: LayerNorm,
}

impl CrossAttentionBlock {
    /// A block of width `d_model` with `heads` heads and a feed-forward layer of `ff`.
    pub fn new(d_model: usize, heads: usize, ff: usize, vb: VarBuilder<'_>) -> Result<Self> {
        Ok(Self {
            heads,
            query: linear(d_model, d_model, vb.pp("query"))?,
            key: linear(d_model, d_model, vb.pp("key"))?,
            value: linear(d_model, d_model, vb.pp("value"))?,
            out: linear(d_model, d_model, vb.pp("out"))?,
            norm_attention: layer_norm(d_model, 1e-5, vb.pp("norm_attention"))?,
            ff_in: linear(d_model, ff, vb.pp("ff_in"))?,
            ff_out: linear(ff, d_model, vb.pp("ff_out"))?,
            norm_ff: layer_norm(d_model, 1e-5, vb.pp("norm_ff"))?,
        })
    }

    /// `queries` `[B, L, d]`, each attending to the keys `[B·T, G, d]` of its `T` steps;
    /// returns `[B·T, L, d]`. The query projection is made once per sequence, not per step.
    pub fn forward(
        &self,
        queries: &Tensor,
        keys: &Tensor,
        dropout: &mut Dropout<'_>,
    ) -> Result<Tensor> {
        Ok(self.forward_matched(queries, keys, dropout)?.0)
    }

    /// As [`CrossAttentionBlock::forward`], and how well each query matched the keys, head by
    /// head, `[B·T, L, heads]`: the log of the mean over the keys of e^score. The softmax
    /// keeps which key a query matches and not how well, and the LayerNorms keep no scale,
    /// so the output alone reads a word whose thing is in view much as one whose is not.
    pub fn forward_matched(
        &self,
        queries: &Tensor,
        keys: &Tensor,
        dropout: &mut Dropout<'_>,
    ) -> Result<(Tensor, Tensor)> {
        let (b, l, d) = queries.dims3()?;
        let (n, g, _) = keys.dims3()?;
        let t = n / b.max(1);
        let h = self.heads;
        let per_step = |x: &Tensor| -> Result<Tensor> {
            x.unsqueeze(1)?
                .broadcast_as((b, t, l, d))?
                .reshape((n, l, d))
        };
        let split = |x: Tensor, len: usize| -> Result<Tensor> {
            x.reshape((n, len, h, d / h))?.transpose(1, 2)?.contiguous()
        };
        let q = split(per_step(&self.query.forward(queries)?)?, l)?;
        let queries = per_step(queries)?;
        let k = split(self.key.forward(keys)?, g)?;
        let v = split(self.value.forward(keys)?, g)?;
        let scores = (q.matmul(&k.t()?)? / ((d / h) as f64).sqrt())?;
        let matched = (scores.log_sum_exp(D::Minus1)? - (g as f64).ln())?
            .transpose(1, 2)?
            .contiguous()?;
        let weights = candle_nn::ops::softmax_last_dim(&scores)?;
        let context = weights
            .matmul(&v)?
            .transpose(1, 2)?
            .contiguous()?
            .reshape((n, l, d))?;
        let attended = dropout.apply(&self.out.forward(&context)?)?;
        let x = self.norm_attention.forward(&(&queries + attended)?)?;
        let ff = self.ff_out.forward(&self.ff_in.forward(&x)?.relu()?)?;
        let ff = dropout.apply(&ff)?;
        Ok((self.norm_ff.forward(&(x + ff)?)?, matched))
    }
}

/// The mean of `x` `[N, L, d]` over the tokens `mask` `[N, L]` (1 for a token, 0 for
/// padding) keeps.
pub fn masked_mean(x: &Tensor, mask: &Tensor) -> Result<Tensor> {
    let mask = mask.to_dtype(DType::F32)?.unsqueeze(D::Minus1)?;
    let sum = x.broadcast_mul(&mask)?.sum(1)?;
    let count = mask.sum(1)?.clamp(1.0, f64::INFINITY)?;
    sum.broadcast_div(&count)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use candle_nn::VarMap;
    use rand::SeedableRng;

    #[test]
    fn the_position_code_starts_at_sine_zero_cosine_one() {
        let p = position_code(3, 4, &Device::Cpu).unwrap();
        let v = p.to_vec2::<f32>().unwrap();
        assert_eq!(v[0], [0.0, 1.0, 0.0, 1.0]);
        assert!((v[1][0] - 1f32.sin()).abs() < 1e-6);
        assert!((v[1][2] - (1.0f64 / 100.0).sin() as f32).abs() < 1e-6);
    }

    #[test]
    fn padding_does_not_move_the_masked_mean() {
        let x = Tensor::from_vec(
            vec![1f32, 2.0, 3.0, 4.0, 100.0, 100.0],
            (1, 3, 2),
            &Device::Cpu,
        )
        .unwrap();
        let mask = Tensor::from_vec(vec![1f32, 1.0, 0.0], (1, 3), &Device::Cpu).unwrap();
        let m = masked_mean(&x, &mask).unwrap().to_vec2::<f32>().unwrap();
        assert_eq!(m, [[2.0, 3.0]]);
    }

    #[test]
    fn the_block_keeps_shapes_and_normalises_each_row() {
        let vm = VarMap::new();
        let vb = VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu);
        let block = CrossAttentionBlock::new(8, 2, 16, vb).unwrap();
        let q = Tensor::randn(0f32, 1.0, (3, 5, 8), &Device::Cpu).unwrap();
        let k = Tensor::randn(0f32, 1.0, (6, 16, 8), &Device::Cpu).unwrap();
        let y = block.forward(&q, &k, &mut Dropout::off()).unwrap();
        assert_eq!(y.dims(), [6, 5, 8]);
        // Post-LayerNorm: every output row has mean 0 and variance 1.
        let rows = y.reshape((30, 8)).unwrap().to_vec2::<f32>().unwrap();
        for r in rows {
            let mean = r.iter().sum::<f32>() / 8.0;
            let var = r.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / 8.0;
            assert!(
                mean.abs() < 1e-4 && (var - 1.0).abs() < 1e-2,
                "{mean} {var}"
            );
        }
    }

    #[test]
    fn the_match_is_each_heads_log_mean_exp_score_and_leaves_the_output_as_it_was() {
        let vm = VarMap::new();
        let vb = VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu);
        let block = CrossAttentionBlock::new(8, 2, 16, vb).unwrap();
        let q = Tensor::randn(0f32, 1.0, (1, 3, 8), &Device::Cpu).unwrap();
        let k = Tensor::randn(0f32, 1.0, (2, 4, 8), &Device::Cpu).unwrap();
        let (y, matched) = block.forward_matched(&q, &k, &mut Dropout::off()).unwrap();
        assert_eq!(matched.dims(), [2, 3, 2]);
        let plain = block.forward(&q, &k, &mut Dropout::off()).unwrap();
        assert_eq!(
            y.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            plain.flatten_all().unwrap().to_vec1::<f32>().unwrap()
        );
        // Worked by hand for query 0, head 0 of step 0: the scaled dot products of its
        // projections with each key's, then ln(mean(e^s)).
        let head = |x: &Tensor| x.narrow(D::Minus1, 0, 4).unwrap();
        let qp = head(
            &block
                .query
                .forward(&q)
                .unwrap()
                .get(0)
                .unwrap()
                .get(0)
                .unwrap(),
        );
        let kp = head(&block.key.forward(&k.get(0).unwrap()).unwrap());
        let s = (kp.matmul(&qp.unsqueeze(1).unwrap()).unwrap() / 2.0)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let want = (s.iter().map(|v| v.exp()).sum::<f32>() / 4.0).ln();
        let got = matched.to_vec3::<f32>().unwrap()[0][0][0];
        assert!((got - want).abs() < 1e-5, "{got} {want}");
        // The other head reads the other half of the projections.
        assert_ne!(matched.to_vec3::<f32>().unwrap()[0][0][1], got);
    }

    #[test]
    fn dropout_repeats_for_a_seed_and_keeps_the_mean() {
        let x = Tensor::ones((100, 100), DType::F32, &Device::Cpu).unwrap();
        let draw = |seed| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            Dropout {
                rate: 0.25,
                rng: Some(&mut rng),
            }
            .apply(&x)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
        };
        let a = draw(1);
        assert_eq!(a, draw(1));
        assert_ne!(a, draw(2));
        let zeros = a.iter().filter(|&&v| v == 0.0).count();
        assert!((2000..3000).contains(&zeros), "{zeros}");
        let mean = a.iter().sum::<f32>() / 10_000.0;
        assert!((mean - 1.0).abs() < 0.05, "{mean}");
    }
}
