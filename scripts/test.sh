#!/usr/bin/env bash
# The tests, on a fresh machine too: installs what they need, then runs them all.
#   Debian's chromium and chromium-driver (apt-get): the operator's page is tested in a real
#     browser;
#   the Python packages of clients/python/requirements.txt (pip): the Python client and the
#     peers that check the exported formats with their own ecosystems' loaders.
# Extra arguments go to cargo test.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! [ -x /usr/bin/chromium ] || ! [ -x /usr/bin/chromedriver ]; then
    sudo=""
    if [ "$(id -u)" != 0 ] && command -v sudo >/dev/null 2>&1; then sudo=sudo; fi
    echo "== apt-get install chromium chromium-driver"
    $sudo apt-get install -y -qq chromium chromium-driver \
        || { $sudo apt-get update -qq && $sudo apt-get install -y -qq chromium chromium-driver; }
fi
echo "== pip install -r clients/python/requirements.txt"
pip install -q -r clients/python/requirements.txt
echo "== cargo test --workspace $*"
cargo test --workspace "$@"
