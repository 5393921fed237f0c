# Sourced by run.sh and test.sh: makes a fresh Debian machine ready to build and run gmipc.
# Installs only what is missing, and only what it can (apt-get as root); says what it did.

gmipc_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

say() { printf 'gmipc setup: %s\n' "$*" >&2; }

ensure_cargo() {
    if ! command -v cargo >/dev/null 2>&1 && [ -x "$HOME/.cargo/bin/cargo" ]; then
        export PATH="$HOME/.cargo/bin:$PATH"
    fi
    if ! command -v cargo >/dev/null 2>&1; then
        say "cargo not found: install a Rust toolchain (1.89 or newer, e.g. with rustup) and retry"
        exit 1
    fi
}

# The software Vulkan adapter (Mesa lavapipe): GMIPC_COMPUTE=auto falls back to it where there
# is no GPU, and the shader tests compare against the CPU reference on it.
ensure_software_vulkan() {
    if ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1; then
        return 0
    fi
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        say "installing the software Vulkan driver (mesa-vulkan-drivers)"
        export DEBIAN_FRONTEND=noninteractive
        apt-get update -qq >/dev/null
        apt-get install -y -qq mesa-vulkan-drivers libvulkan1 >/dev/null
    else
        say "Mesa lavapipe is missing and cannot be installed here (needs root and apt-get):"
        say "install the Debian package mesa-vulkan-drivers; until then shader tests fail"
    fi
}

# Mesa's WSI complains when XDG_RUNTIME_DIR is unset (CI, sudo); compute never presents.
ensure_runtime_dir() {
    if [ -z "${XDG_RUNTIME_DIR:-}" ]; then
        export XDG_RUNTIME_DIR="${TMPDIR:-/tmp}/gmipc-xdg-$(id -u)"
        mkdir -p "$XDG_RUNTIME_DIR" && chmod 700 "$XDG_RUNTIME_DIR"
    fi
}

# The Python clients (clients/python): a virtual environment with the iceoryx2 0.10.0 bindings,
# numpy and mcap from the package registry, at target/pyenv (exported as GMIPC_PYTHON).
ensure_python_clients() {
    local env="$gmipc_root/target/pyenv"
    local want="iceoryx2==0.10.0 numpy mcap"
    if [ -x "$env/bin/python" ] && [ "$(cat "$env/.gmipc-packages" 2>/dev/null)" = "$want" ]; then
        export GMIPC_PYTHON="$env/bin/python"
        return 0
    fi
    if ! command -v python3 >/dev/null 2>&1; then
        say "python3 not found: the Python client tests need python3 (3.9 or newer) with venv"
        exit 1
    fi
    say "installing the Python clients' packages ($want) into target/pyenv"
    mkdir -p "$gmipc_root/target"
    if ! python3 -m venv "$env" >/dev/null 2>&1; then
        if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
            export DEBIAN_FRONTEND=noninteractive
            apt-get update -qq >/dev/null && apt-get install -y -qq python3-venv >/dev/null
            python3 -m venv "$env"
        else
            say "python3 -m venv failed: install python3-venv and retry"
            exit 1
        fi
    fi
    # shellcheck disable=SC2086
    "$env/bin/pip" install -q --disable-pip-version-check $want
    echo "$want" > "$env/.gmipc-packages"
    export GMIPC_PYTHON="$env/bin/python"
}
