"""Print the systemd drop-in that lets vegbot.service reach its jet module, from the config.

The unit denies every IP address but localhost (IPAddressDeny=any); with backend "tcp" the [io]
host is allowed, resolved here, at install time, because the service itself cannot reach a DNS
server. tools/install.sh --service writes the output to
/etc/systemd/system/vegbot.service.d/io-address.conf; for any other backend it prints nothing
and the installer removes the drop-in. Usage: python tools/unit_dropin.py CONFIG"""

from __future__ import annotations

import ipaddress
import socket
import sys

from firmware_io.config import IoConfigError, load_io_config


def addresses(host: str) -> list[str]:
    try:
        return [str(ipaddress.ip_address(host))]
    except ValueError:
        pass
    infos = socket.getaddrinfo(host, None, proto=socket.IPPROTO_TCP)
    return sorted({str(info[4][0]) for info in infos})


def dropin(config: str) -> str:
    io = load_io_config(config)
    if io.backend != "tcp":
        return ""
    try:
        ips = addresses(io.host)
    except OSError as e:
        raise IoConfigError(f"{config}: io.host: cannot resolve {io.host!r}: {e}") from None
    return (
        f"# Written by tools/install.sh from {config} ([io] host = {io.host!r}); rerun it after\n"
        "# changing the host.\n[Service]\n" + "".join(f"IPAddressAllow={ip}\n" for ip in ips)
    )


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print(__doc__.strip().splitlines()[-1], file=sys.stderr)
        return 64
    try:
        sys.stdout.write(dropin(argv[0]))
    except IoConfigError as e:
        print(f"unit_dropin: {e}", file=sys.stderr)
        return 78
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
