//! Detection networks in tch: the trunk, the DenseCap localization layer, the recognition net,
//! the incremental one-vs-all head, training, metrics and COCO-format datasets.
