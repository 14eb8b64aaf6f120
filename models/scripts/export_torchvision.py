#!/usr/bin/env python3
"""Export torchvision's VGG-16 weights as safetensors for hri-models' Vgg16Trunk.

ImageNet weights, where this machine has them (a state_dict .pth or torchvision's hub cache):
    python export_torchvision.py --out vgg16.safetensors --state-dict vgg16-397923af.pth
    python export_torchvision.py --out vgg16.safetensors --imagenet
Random weights for tests, with a reference input and torchvision's features[:30] output:
    python export_torchvision.py --out w.safetensors --random-seed 0 --features-only \
        --reference ref.safetensors --size 64
"""
import argparse
import sys

import torch
import torchvision
from safetensors.torch import save_file


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="output .safetensors (torchvision state_dict names)")
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--random-seed", type=int, help="random weights from torch.manual_seed(SEED)")
    src.add_argument("--state-dict", help="a torchvision vgg16 state_dict saved with torch.save")
    src.add_argument("--imagenet", action="store_true", help="torchvision's IMAGENET1K_V1 weights (hub cache)")
    ap.add_argument("--features-only", action="store_true", help="export only features.* (no classifier)")
    ap.add_argument("--reference", help="also write {input, output}: a random input and features[:30](input)")
    ap.add_argument("--size", type=int, default=64, help="side of the reference input")
    a = ap.parse_args()

    if a.random_seed is not None and a.features_only:
        # torchvision's own builder of vgg16().features, without the 120M-parameter classifier.
        torch.manual_seed(a.random_seed)
        model = torch.nn.Module()
        model.features = torchvision.models.vgg.make_layers(torchvision.models.vgg.cfgs["D"], batch_norm=False)
    elif a.random_seed is not None:
        torch.manual_seed(a.random_seed)
        model = torchvision.models.vgg16(weights=None)
    elif a.state_dict:
        model = torchvision.models.vgg16(weights=None)
        model.load_state_dict(torch.load(a.state_dict, map_location="cpu", weights_only=True))
    else:
        model = torchvision.models.vgg16(weights=torchvision.models.VGG16_Weights.IMAGENET1K_V1)
    model.eval()
    sd = {k: v.contiguous() for k, v in model.state_dict().items() if not a.features_only or k.startswith("features.")}
    save_file(sd, a.out)
    print(f"wrote {len(sd)} tensors to {a.out}")

    if a.reference:
        g = torch.Generator().manual_seed(1234)
        x = torch.randn(1, 3, a.size, a.size, generator=g)
        with torch.no_grad():
            y = model.features[:30](x)
        save_file({"input": x.contiguous(), "output": y.contiguous()}, a.reference)
        print(f"wrote reference input {tuple(x.shape)} and output {tuple(y.shape)} to {a.reference}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
