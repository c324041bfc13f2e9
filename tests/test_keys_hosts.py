"""``valter keys init --host``: what a certificate's extra name may be (issue 11, outsider
finding 9: '', '*', 'bad host name!' and a 5000-character name went into every
certificate's SAN). From the rules --help and docs/security.md state: an IP address, or an
RFC 1123 host name of at most 253 characters, no wildcard. The command's exit code 2 for
each refusal is a row of tests/test_cli_bad_input.py."""

from __future__ import annotations

import pytest


@pytest.mark.parametrize(
    ("name", "ok"),
    [
        ("gateway.cell1.lan", True),  # docs/security.md's example
        ("10.0.7.2", True),
        ("::1", True),
        ("probe-2.xn--bcher-kva.example", True),
        ("a" * 63 + ".lan", True),
        (".".join(["a" * 63] * 3 + ["a" * 61]), True),  # 253 characters
        (".".join(["a" * 63] * 3 + ["a" * 62]), False),  # 254
        ("a" * 64 + ".lan", False),
        ("", False),
        ("*", False),
        ("*.lan", False),
        ("bad host name!", False),
        ("-lead.lan", False),
        ("trail-.lan", False),
        ("a..b", False),
        ("lan.", False),
        ("1.2.3", False),  # not an address, and a name's last label is not all digits
        ("under_score.lan", False),
    ],
)
def test_a_certificate_host_is_an_ip_address_or_an_rfc1123_name(name: str, ok: bool):
    from valter.security.pki import check_host

    if ok:
        assert check_host(name) == name
    else:
        with pytest.raises(ValueError, match="allowed: an IP address, or a DNS name"):
            check_host(name)
