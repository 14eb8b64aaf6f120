//! Hand-written bindings to the parts of PocketSphinx 5prealpha (`pocketsphinx.h`,
//! `ps_search.h`) and SphinxBase (`cmd_ln.h`, `err.h`) that the decoder uses.

#![allow(non_camel_case_types)]

use std::ffi::{c_char, c_int, c_void};

/// Opaque `cmd_ln_t`: a parsed configuration.
#[repr(C)]
pub struct cmd_ln_t {
    _private: [u8; 0],
}

/// Opaque `arg_t`: argument definitions.
#[repr(C)]
pub struct arg_t {
    _private: [u8; 0],
}

/// Opaque `ps_decoder_t`.
#[repr(C)]
pub struct ps_decoder_t {
    _private: [u8; 0],
}

/// Opaque `ps_seg_t`: iterator over the words of a hypothesis.
#[repr(C)]
pub struct ps_seg_t {
    _private: [u8; 0],
}

extern "C" {
    pub fn ps_args() -> *const arg_t;
    pub fn cmd_ln_parse_r(
        inout_cmdln: *mut cmd_ln_t,
        defn: *const arg_t,
        argc: i32,
        argv: *mut *mut c_char,
        strict: i32,
    ) -> *mut cmd_ln_t;
    pub fn cmd_ln_free_r(cmdln: *mut cmd_ln_t) -> c_int;
    pub fn err_set_logfp(stream: *mut c_void);

    pub fn ps_init(config: *mut cmd_ln_t) -> *mut ps_decoder_t;
    pub fn ps_free(ps: *mut ps_decoder_t) -> c_int;
    pub fn ps_add_word(ps: *mut ps_decoder_t, word: *const c_char, phones: *const c_char, update: c_int) -> c_int;
    pub fn ps_lookup_word(ps: *mut ps_decoder_t, word: *const c_char) -> *mut c_char;
    pub fn ps_start_utt(ps: *mut ps_decoder_t) -> c_int;
    pub fn ps_process_raw(
        ps: *mut ps_decoder_t,
        data: *const i16,
        n_samples: usize,
        no_search: c_int,
        full_utt: c_int,
    ) -> c_int;
    pub fn ps_end_utt(ps: *mut ps_decoder_t) -> c_int;
    pub fn ps_get_hyp(ps: *mut ps_decoder_t, out_best_score: *mut i32) -> *const c_char;
    pub fn ps_get_n_frames(ps: *mut ps_decoder_t) -> c_int;
    pub fn ps_seg_iter(ps: *mut ps_decoder_t) -> *mut ps_seg_t;
    pub fn ps_seg_next(seg: *mut ps_seg_t) -> *mut ps_seg_t;
    pub fn ps_seg_word(seg: *mut ps_seg_t) -> *const c_char;
    pub fn ps_seg_frames(seg: *mut ps_seg_t, out_sf: *mut c_int, out_ef: *mut c_int);

    pub fn ps_set_search(ps: *mut ps_decoder_t, name: *const c_char) -> c_int;
    pub fn ps_set_jsgf_string(ps: *mut ps_decoder_t, name: *const c_char, jsgf_string: *const c_char) -> c_int;
    pub fn ps_set_allphone_file(ps: *mut ps_decoder_t, name: *const c_char, path: *const c_char) -> c_int;
}

/// `ps_lookup_word` returns memory from SphinxBase's `ckd_salloc` (plain `malloc`).
pub unsafe fn free_c_string(p: *mut c_char) {
    // SAFETY: the caller passes a pointer allocated with malloc by PocketSphinx, or null.
    unsafe { libc::free(p.cast()) }
}
