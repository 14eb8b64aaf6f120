//! Fails when libtorch is missing or broken, so a bad install fails CI rather than the demo.

use tch::{nn, nn::Module, Device, Kind, Tensor};

#[test]
fn convolution_runs_and_matches_hand_computed_sum() {
    let vs = nn::VarStore::new(Device::Cpu);
    let cfg = nn::ConvConfig { bias: false, ..Default::default() };
    let conv = nn::conv2d(vs.root(), 1, 1, 2, cfg);
    tch::no_grad(|| {
        let mut ws = conv.ws.shallow_clone();
        let _ = ws.fill_(1.0);
    });
    let x = Tensor::arange(9, (Kind::Float, Device::Cpu)).view([1, 1, 3, 3]);
    let y = conv.forward(&x);
    assert_eq!(y.size(), vec![1, 1, 2, 2]);
    // Windows of [[0,1,2],[3,4,5],[6,7,8]] summed: 0+1+3+4, 1+2+4+5, 3+4+6+7, 4+5+7+8.
    let got: Vec<f32> = Vec::<f32>::try_from(y.flatten(0, -1)).expect("tensor to vec");
    assert_eq!(got, vec![8.0, 12.0, 20.0, 24.0]);
}
