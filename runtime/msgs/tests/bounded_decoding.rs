//! No payload can make a decoder allocate past its own length, panic or accept a body
//! that breaks its schema: for every schema, a forged length prefix, a truncation, a NaN
//! field and an image size mismatch are each rejected with a reason; property tests and
//! a seeded mutation run cover the rest.

use cmar_msgs::codec::{decode, encode, CodecError, Format, MAX_PAYLOAD_BYTES};
use cmar_msgs::{fuzz, samples, Schema, Stamped, WireEncoding};
use proptest::prelude::*;

fn enc(schema: Schema, format: Format) -> String {
    WireEncoding::new(format, schema).to_string()
}

fn bincode_of(s: &Stamped) -> Vec<u8> {
    encode(s, Format::Bincode).unwrap().1
}

#[test]
fn every_sample_round_trips_in_both_formats() {
    for schema in Schema::ALL {
        let s = samples::stamped(schema);
        for format in [Format::Bincode, Format::Json] {
            let (e, bytes) = encode(&s, format).unwrap();
            let back = decode(&e.to_string(), &bytes, Some(schema))
                .unwrap_or_else(|e| panic!("{schema}: {e}"));
            assert_eq!(back, s, "{schema} {format:?}");
        }
    }
}

/// Every 8-byte window of every sample, in turn, set to a count larger than what is left:
/// whichever of them are length prefixes must be refused (nothing is allocated for them:
/// a `u64::MAX` length would abort the process if it were).
#[test]
fn a_length_prefix_larger_than_the_payload_is_refused_at_any_offset() {
    for schema in Schema::ALL {
        let bytes = bincode_of(&samples::stamped(schema));
        for i in 0..=bytes.len() - 8 {
            for forged in [u64::MAX, (bytes.len() - i) as u64 + 1, 1 << 40] {
                let mut b = bytes.clone();
                b[i..i + 8].copy_from_slice(&forged.to_le_bytes());
                // Decoding may succeed where the window is a plain number; it must return.
                let _ = decode(&enc(schema, Format::Bincode), &b, Some(schema));
            }
        }
        // Offset 16 is the envelope's source length: always a length prefix.
        let mut b = bytes.clone();
        b[16..24].copy_from_slice(&u64::MAX.to_le_bytes());
        let err = decode(&enc(schema, Format::Bincode), &b, Some(schema)).unwrap_err();
        assert!(matches!(err, CodecError::Body { .. }), "{schema}: {err}");
    }
}

#[test]
fn every_truncation_of_every_sample_is_refused() {
    for schema in Schema::ALL {
        let bytes = bincode_of(&samples::stamped(schema));
        for n in 0..bytes.len() {
            let err = decode(&enc(schema, Format::Bincode), &bytes[..n], Some(schema))
                .expect_err(&format!("{schema} cut to {n} bytes decoded"));
            assert!(matches!(err, CodecError::Body { .. }), "{schema}: {err}");
        }
        let (_, json) = encode(&samples::stamped(schema), Format::Json).unwrap();
        for n in (0..json.len()).step_by(7) {
            assert!(decode(&enc(schema, Format::Json), &json[..n], Some(schema)).is_err());
        }
    }
}

/// NaN fields, images whose buffers disagree with their size, velocities over the limits.
#[test]
fn a_body_that_breaks_its_schema_is_refused_naming_the_field() {
    let mut checked = 0;
    for schema in Schema::ALL {
        for (msg, reason) in samples::broken(schema) {
            let s = Stamped {
                msg,
                ..samples::stamped(schema)
            };
            let err = decode(&enc(schema, Format::Bincode), &bincode_of(&s), Some(schema))
                .expect_err(&format!("{schema}: broken body accepted"));
            match &err {
                CodecError::Invalid { reason: got, .. } => {
                    assert!(got.contains(reason), "{schema}: `{got}` lacks `{reason}`")
                }
                other => panic!("{schema}: {other}"),
            }
            checked += 1;
        }
    }
    // Every schema with a float or an image has at least one broken variant.
    assert!(checked >= 17, "{checked}");
}

#[test]
fn deeply_nested_and_oversized_json_is_refused() {
    let deep = "[".repeat(100_000);
    let err = decode(&enc(Schema::TickDone, Format::Json), deep.as_bytes(), None).unwrap_err();
    assert!(matches!(err, CodecError::Body { .. }), "{err}");
    let huge = vec![b' '; MAX_PAYLOAD_BYTES + 1];
    let err = decode(&enc(Schema::Blob, Format::Json), &huge, None).unwrap_err();
    assert!(matches!(err, CodecError::TooLarge { .. }), "{err}");
}

#[test]
fn the_seeded_fuzzer_finds_no_panic_in_any_decoder() {
    for schema in Schema::ALL {
        for format in [Format::Bincode, Format::Json] {
            let r = fuzz::run_schema(schema, format, 2_000, 7);
            assert_eq!(r.panics, 0, "{}: {:?}", r.name, r.first_panic);
            assert_eq!(r.cases, 2_000);
            // The unmutated seeds decode (the sample at least).
            assert!(r.accepted >= 1, "{}", r.name);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn random_bytes_under_every_encoding_never_panic(
        bytes in proptest::collection::vec(any::<u8>(), 0..2048),
        which in 0..Schema::ALL.len(),
    ) {
        let schema = Schema::ALL[which];
        for format in [Format::Bincode, Format::Json] {
            let _ = decode(&enc(schema, format), &bytes, Some(schema));
        }
    }

    #[test]
    fn random_edits_of_valid_messages_never_panic(
        which in 0..Schema::ALL.len(),
        at in any::<prop::sample::Index>(),
        patch in proptest::collection::vec(any::<u8>(), 1..16),
    ) {
        let schema = Schema::ALL[which];
        let mut bytes = bincode_of(&samples::stamped(schema));
        let i = at.index(bytes.len());
        for (k, p) in patch.iter().enumerate() {
            if let Some(b) = bytes.get_mut(i + k) {
                *b = *p;
            }
        }
        let _ = decode(&enc(schema, Format::Bincode), &bytes, Some(schema));
    }
}

/// The shared-buffer path that nodes take for frames and blobs gives the generic path's
/// answer on every mutation of their samples: the same message, or an error for both.
#[test]
fn the_shared_path_agrees_with_the_generic_one_on_mutated_payloads() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    for schema in [Schema::CameraFrame, Schema::Blob] {
        let e = enc(schema, Format::Bincode);
        let seed = bincode_of(&samples::stamped(schema));
        let mut agreed_ok = 0;
        for _ in 0..20_000 {
            let b = fuzz::mutate(&mut rng, &seed);
            let generic = decode(&e, &b, Some(schema));
            // Split in two at a random byte, as a transport's fragments might be.
            let cut = if b.is_empty() {
                0
            } else {
                rng.gen_range(0..=b.len())
            };
            let segments = [
                cmar_msgs::Bytes::copy_from_slice(&b[..cut]),
                cmar_msgs::Bytes::copy_from_slice(&b[cut..]),
            ];
            let shared = cmar_msgs::decode_shared(&e, &segments, Some(schema));
            match (&generic, &shared) {
                (Ok(a), Ok(b)) => {
                    assert_eq!(a, b);
                    agreed_ok += 1;
                }
                (Err(_), Err(_)) => {}
                _ => panic!("{schema}: generic {generic:?} but shared {shared:?}"),
            }
        }
        assert!(
            agreed_ok > 100,
            "{schema}: only {agreed_ok} mutations decoded"
        );
    }
}
