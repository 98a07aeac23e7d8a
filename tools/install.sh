#!/usr/bin/env bash
# Set-up on a fresh Debian machine. Idempotent: a second run only checks.
#
#   tools/install.sh              system packages, then a venv at .venv in this checkout with
#                                 vegbot installed editable (development, CI, the README's set-up)
#   tools/install.sh --service    the appliance: a venv at /opt/vegbot/.venv (vegbot installed from
#                                 this checkout), /etc/vegbot/vegbot.toml from the example (only
#                                 if absent), the unit and its [io] drop-in, `systemd-analyze
#                                 verify` on the installed unit, then daemon-reload and enable
#   tools/install.sh --uninstall  disable and remove the unit and /opt/vegbot; keeps the config
#                                 and the state directory (/var/lib/vegbot: audit log, models)
#
# --root DIR installs into DIR instead of / (an image being built, or a test); it implies
# --no-apt and talks to no running systemd. $VEGBOT_PIP_ARGS is added to the service venv's pip
# install (e.g. "--no-index --find-links /media/usb/wheels" for an offline box).
set -euo pipefail
cd "$(dirname "$0")/.."
CHECKOUT=$PWD
ARGS=("$@")

MODE=dev
ROOT=""
APT=yes
while (($#)); do
    case "$1" in
        --service) MODE=service ;;
        --uninstall) MODE=uninstall ;;
        --root) ROOT=$(realpath -m "${2:?--root needs a directory}"); APT=no; shift ;;
        --root=*) ROOT=$(realpath -m "${1#--root=}"); APT=no ;;
        --no-apt) APT=no ;;
        -h|--help) sed -n '2,17p' "$0"; exit 0 ;;
        *) echo "install.sh: unknown argument $1 (see --help)" >&2; exit 64 ;;
    esac
    shift
done

say() { echo "install.sh: $*"; }

# systemd: systemd-analyze (unit check) and systemd-journald (journal test); not started here.
APT_PACKAGES=(libsystemd-dev pkg-config socat mbpoll systemd)
apt_packages() {
    local missing=() p
    for p in "${APT_PACKAGES[@]}"; do
        dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
    done
    if ((${#missing[@]})); then
        SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
        $SUDO apt-get update -qq
        DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
    fi
}

dev_install() {
    apt_packages
    PY=${PYTHON:-python3}
    [ -x .venv/bin/python ] || "$PY" -m venv .venv
    # systemd-python builds from source against libsystemd; torch is pinned to the CPU wheel.
    .venv/bin/python -m pip install -q --upgrade pip >/dev/null
    .venv/bin/python -m pip install -q -e '.[dev]'
}

OPT=$ROOT/opt/vegbot
ETC=$ROOT/etc/vegbot
UNIT_DIR=$ROOT/etc/systemd/system
UNIT=$UNIT_DIR/vegbot.service
DROPIN=$UNIT_DIR/vegbot.service.d/io-address.conf

systemd_running() { [ -z "$ROOT" ] && [ -d /run/systemd/system ]; }

need_root() {
    if [ -z "$ROOT" ] && [ "$(id -u)" -ne 0 ]; then
        exec sudo "$0" "${ARGS[@]}"
    fi
}

verify_unit() {
    # verify needs ExecStart to exist where the unit says; under --root, check a copy whose
    # paths point into the root (the drop-in travels with it, beside it).
    local unit=$UNIT check
    if [ -n "$ROOT" ]; then
        check=$(mktemp -d)
        sed "s#/opt/vegbot/#$OPT/#g" "$UNIT" > "$check/vegbot.service"
        if [ -f "$DROPIN" ]; then
            mkdir "$check/vegbot.service.d" && cp "$DROPIN" "$check/vegbot.service.d/"
        fi
        unit=$check/vegbot.service
    fi
    local err
    err=$(systemd-analyze verify "$unit" 2>&1 >/dev/null) || { echo "$err" >&2; exit 1; }
    [ -n "${check:-}" ] && rm -r "$check"
    # verify exits 0 on directives it ignores, so anything on stderr is a failure (docs/method.md).
    if [ -n "$err" ]; then
        echo "$err" >&2
        say "systemd-analyze verify complained about $UNIT"
        exit 1
    fi
    say "systemd-analyze verify: $UNIT is clean"
}

service_install() {
    need_root
    [ "$APT" = yes ] && apt_packages
    install -d -m 0755 "$OPT" "$ETC" "$UNIT_DIR"
    PY=${PYTHON:-python3}
    if [ ! -x "$OPT/.venv/bin/python" ]; then
        "$PY" -m venv "$OPT/.venv"
        "$OPT/.venv/bin/python" -m pip install -q --upgrade pip >/dev/null
    fi
    # Not editable: the service runs what was installed, not whatever this checkout holds later.
    # shellcheck disable=SC2086
    # From a copy: building in the checkout would leave build/ behind in it.
    local src
    src=$(mktemp -d)
    tar -C "$CHECKOUT" --exclude=./.venv --exclude=./.git --exclude=./build -cf - . | tar -C "$src" -xf -
    "$OPT/.venv/bin/python" -m pip install -q ${VEGBOT_PIP_ARGS:-} "$src"
    rm -rf "$src"
    rm -rf "$OPT/docs" && cp -r "$CHECKOUT/docs" "$OPT/docs"  # the unit's Documentation=
    if [ -e "$ETC/vegbot.toml" ]; then
        say "$ETC/vegbot.toml exists: kept as it is"
    else
        install -m 0644 "$CHECKOUT/systemd/vegbot.toml.example" "$ETC/vegbot.toml"
        say "wrote $ETC/vegbot.toml from systemd/vegbot.toml.example: set the cameras and [io]"
    fi
    "$OPT/.venv/bin/vegbot" check-config "$ETC/vegbot.toml"
    install -m 0644 "$CHECKOUT/systemd/vegbot.service" "$UNIT"
    local text
    text=$("$OPT/.venv/bin/python" "$CHECKOUT/tools/unit_dropin.py" "$ETC/vegbot.toml")
    if [ -n "$text" ]; then
        install -d -m 0755 "$(dirname "$DROPIN")"
        printf '%s\n' "$text" > "$DROPIN"
        say "wrote $DROPIN: $(grep -c '^IPAddressAllow=' "$DROPIN") address(es) allowed"
    elif [ -e "$DROPIN" ]; then
        rm "$DROPIN"
        rmdir --ignore-fail-on-non-empty "$(dirname "$DROPIN")"
    fi
    verify_unit
    if systemd_running; then
        systemctl daemon-reload
        systemctl enable vegbot.service
        say "enabled; start it with: systemctl start vegbot (journal: journalctl -u vegbot)"
    else
        # Enabling is only a symlink, which systemctl makes offline too.
        systemctl --root="${ROOT:-/}" enable vegbot.service >/dev/null 2>&1 \
            || say "could not enable vegbot.service offline"
        say "PID 1 is not systemd (or --root): skipped daemon-reload; vegbot starts at next boot"
    fi
}

service_uninstall() {
    need_root
    if systemd_running; then
        systemctl disable --now vegbot.service 2>/dev/null || true
    elif [ -e "$UNIT" ]; then
        systemctl --root="${ROOT:-/}" disable vegbot.service >/dev/null 2>&1 || true
    fi
    rm -f "$UNIT" "$DROPIN"
    [ -d "$(dirname "$DROPIN")" ] && rmdir --ignore-fail-on-non-empty "$(dirname "$DROPIN")"
    rm -rf "$OPT"
    systemd_running && systemctl daemon-reload
    say "removed the unit and /opt/vegbot; kept $ETC and the state directory (/var/lib/vegbot)"
}

case "$MODE" in
    dev) dev_install ;;
    service) service_install ;;
    uninstall) service_uninstall ;;
esac
