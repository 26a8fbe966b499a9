# Sourced by build.sh and test.sh: ensure_packages NAME PACKAGE... installs
# the Debian packages that are missing with apt-get (as root), or says which
# are missing and exits 1 when not root. NAME is the calling script's name.
ensure_packages() {
    local name=$1
    shift
    local missing=() p
    for p in "$@"; do
        dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
    done
    ((${#missing[@]})) || return 0
    echo "installing ${missing[*]}" >&2
    if [ "$(id -u)" != 0 ]; then
        echo "$name: ${missing[*]} missing; run as root or install them with apt-get" >&2
        exit 1
    fi
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >&2
    apt-get install -y -qq "${missing[@]}" >/dev/null
}
