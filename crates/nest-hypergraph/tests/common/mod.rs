//! Shared test helpers: dense reference products and the golden vectors.
#![allow(clippy::unwrap_used, clippy::expect_used)]
#![allow(dead_code)]

/// `A B` for dense row-major `a [p, q]`, `b [q, r]`.
pub fn dense_matmul(a: &[f32], b: &[f32], p: usize, q: usize, r: usize) -> Vec<f32> {
    let mut out = vec![0.0; p * r];
    for i in 0..p {
        for j in 0..q {
            for k in 0..r {
                out[i * r + k] += a[i * q + j] * b[j * r + k];
            }
        }
    }
    out
}

/// `Hᵀ X` for dense row-major `h [n, m]`, `x [n, d]`.
pub fn dense_ht_x(h: &[f32], x: &[f32], n: usize, m: usize, d: usize) -> Vec<f32> {
    let ht: Vec<f32> = (0..m * n).map(|k| h[(k % n) * m + k / n]).collect();
    dense_matmul(&ht, x, m, n, d)
}

/// `H Y` for dense row-major `h [n, m]`, `y [m, d]`.
pub fn dense_h_y(h: &[f32], y: &[f32], n: usize, m: usize, d: usize) -> Vec<f32> {
    dense_matmul(h, y, n, m, d)
}

/// The golden HGNN case: dense inputs from `tests/golden/reference.json`.
pub struct Golden {
    pub n: usize,
    pub m: usize,
    pub d: usize,
    pub h: Vec<f32>,
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    pub edge_weights: Vec<f32>,
    pub hgnn_conv: Vec<f32>,
    pub ht_x: Vec<f32>,
    pub h_y: Vec<f32>,
}

pub fn golden() -> Golden {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden/reference.json");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let g = &json["hgnn"];
    let flat = |key: &str| -> Vec<f32> {
        g[key]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|row| match row.as_array() {
                Some(r) => r
                    .iter()
                    .map(|v| v.as_f64().unwrap() as f32)
                    .collect::<Vec<_>>(),
                None => vec![row.as_f64().unwrap() as f32],
            })
            .collect()
    };
    let size = |key: &str| g[key].as_u64().unwrap() as usize;
    Golden {
        n: size("n"),
        m: size("m"),
        d: size("d"),
        h: flat("h"),
        x: flat("x"),
        y: flat("y"),
        edge_weights: flat("edge_weights"),
        hgnn_conv: flat("hgnn_conv"),
        ht_x: flat("ht_x"),
        h_y: flat("h_y"),
    }
}
