//! Tts actor: speaks `Say` requests with Festival (espeak-ng as fallback) and reports
//! `Spoken` when the audio has finished, so the dialogue can wait for the robot to stop talking.
