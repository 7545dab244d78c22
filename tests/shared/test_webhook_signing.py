"""The Standard Webhooks algorithm, checked against the specification's published test vectors.

The vectors are those of the reference Python library's tests, standard-webhooks/standard-webhooks,
libraries/python/tests/test_webhooks.py (test_sign_function, test_sign_function_binary_payload,
test_invalid_signature_raises_error, test_signature_verification_with_unpadded_secret)."""

import base64

import pytest

from shared.webhook_signing import WebhookVerificationError, headers, new_secret, sign, verify

MSG_ID = "msg_p5jXN8AQM9LWM0D4loKWxJek"
SECRET = "whsec_MfKQ9r8GKYqrTwjUPD8ILPZIo2LaLaSw"
TIMESTAMP = 1614265330
PAYLOAD = b'{"test": 2432232314}'
SIGNATURE = "v1,g0hM9SsE+OTPJTGt/tmIKtSyZlE3uFJELVlNIOLJ1OE="
BINARY_PAYLOAD_SIGNATURE = "v1,sEcZ042G8Crqgxbybb3y0eDxQR3TcfYsk11I1XULhSI="
WRONG_SIGNATURE = "v1,g0hM9SsE+OTPJTGt/tmIKtSyZlE3uFJELVlNIOLJ1OA="


def vector_headers(signature: str = SIGNATURE) -> dict[str, str]:
    return {"webhook-id": MSG_ID, "webhook-timestamp": str(TIMESTAMP), "webhook-signature": signature}


def test_sign_matches_the_published_vectors() -> None:
    assert sign(SECRET, MSG_ID, TIMESTAMP, PAYLOAD) == SIGNATURE
    assert sign(SECRET, MSG_ID, TIMESTAMP, bytes(range(256))) == BINARY_PAYLOAD_SIGNATURE
    assert sign(SECRET.removeprefix("whsec_"), MSG_ID, TIMESTAMP, PAYLOAD) == SIGNATURE


def test_verify_accepts_the_vector_and_refuses_a_changed_one() -> None:
    verify(SECRET, vector_headers(), PAYLOAD, now=TIMESTAMP + 10)
    with pytest.raises(WebhookVerificationError, match="no v1 signature"):
        verify(SECRET, vector_headers(WRONG_SIGNATURE), PAYLOAD, now=TIMESTAMP)
    with pytest.raises(WebhookVerificationError, match="no v1 signature"):
        verify(SECRET, vector_headers(), PAYLOAD + b" ", now=TIMESTAMP)


def test_verify_finds_the_valid_one_of_several_signatures() -> None:
    several = f"v2,{SIGNATURE[3:]} {WRONG_SIGNATURE} {SIGNATURE}"
    verify(SECRET, vector_headers(several), PAYLOAD, now=TIMESTAMP)


def test_verify_refuses_a_timestamp_out_of_tolerance_and_missing_headers() -> None:
    with pytest.raises(WebhookVerificationError, match="more than 300 s"):
        verify(SECRET, vector_headers(), PAYLOAD, now=TIMESTAMP + 301)
    with pytest.raises(WebhookVerificationError, match="more than 300 s"):
        verify(SECRET, vector_headers(), PAYLOAD, now=TIMESTAMP - 301)
    for missing in vector_headers():
        partial = {k: v for k, v in vector_headers().items() if k != missing}
        with pytest.raises(WebhookVerificationError, match="missing or malformed"):
            verify(SECRET, partial, PAYLOAD, now=TIMESTAMP)


def test_unpadded_secrets_sign_as_their_padded_form() -> None:
    for unpadded in ("MfKQ9r8GKYqrTwjUPD8ILPZIo2LaLaS", "MfKQ9r8GKYqrTwjUPD8ILPZIo2LaLaSwBr"):
        padded = unpadded + "=" * (-len(unpadded) % 4)
        assert sign(unpadded, MSG_ID, TIMESTAMP, PAYLOAD) == sign(padded, MSG_ID, TIMESTAMP, PAYLOAD)


def test_new_secrets_are_distinct_32_byte_keys_that_round_trip() -> None:
    first, second = new_secret(), new_secret()
    assert first != second and first.startswith("whsec_")
    assert len(base64.b64decode(first.removeprefix("whsec_"))) == 32
    verify(first, headers(first, "msg_x", b"{}"), b"{}")
    with pytest.raises(WebhookVerificationError):
        verify(second, headers(first, "msg_x", b"{}"), b"{}")


def test_a_malformed_secret_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="whsec_ followed by base64"):
        sign("whsec_not base64!", MSG_ID, TIMESTAMP, PAYLOAD)
    with pytest.raises(ValueError, match="empty"):
        sign("whsec_", MSG_ID, TIMESTAMP, PAYLOAD)
