"""Which ``--scheduler`` addresses are refused as unencrypted off this machine (client.transport)."""

import pytest
from phong_pipeline.client import transport


@pytest.mark.parametrize("address, refused", [
    ("tcp://10.1.2.3:8786", True), ("10.1.2.3:8786", True),  # no scheme: Dask's default, tcp
    ("ws://10.1.2.3:8786", True), ("ucx://10.1.2.3:8786", True),  # unencrypted too
    ("tls://10.1.2.3:8786", False), ("wss://10.1.2.3:8786", False),
    ("tcp://127.0.0.1:8786", False), ("tcp://localhost:8786", False),
    ("tcp://[::1]:8786", False), ("tcp://[::1]", False), ("tcp://[2001:db8::1]:8786", True),
    ("tcp://no-such-host.invalid:8786", True),  # a name that does not resolve is not this machine
])
def test_unencrypted_off_this_machine_is_refused(address, refused):
    assert transport.plain_off_machine(address) is refused
    why = transport.refusal(address, False)
    assert (why is not None) is refused
    if refused:
        assert transport.OPTION in why and "tls://" in why
    assert transport.refusal(address, True) is None  # --insecure-transport: a warning, not a refusal
