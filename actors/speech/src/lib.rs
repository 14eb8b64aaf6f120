//! Speech actor: turns audio (WAV, PCM chunks over the bus, microphone) or typed text into
//! an `Intent`, decoding with CMU PocketSphinx and a JSGF grammar built from the current labels.
