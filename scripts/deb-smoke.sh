#!/usr/bin/env bash
# Builds the Debian package (`cargo deb`), installs it, runs the installed /usr/bin/overmend
# (--version, man page, one merge of a bundled case checked by `overmend check`), checks that
# Depends names the package of every shared library the binary links, then removes the package.
# Called by scripts/test.sh; OVERMEND_SKIP_DEB=1 skips it. Installing needs root (CI) or
# password-less sudo; without either, the package is built and inspected but not installed.
set -euo pipefail
cd "$(dirname "$0")/.."
start=$(date +%s)
export CARGO_TERM_COLOR=never
if ! command -v cargo-deb >/dev/null; then
  cargo install --locked cargo-deb@3.8.0
fi
cargo build --release --locked
rm -rf target/assets
target/release/overmend __assets target/assets
rm -f target/debian/overmend_*.deb
cargo deb --no-build --locked
deb=$(ls target/debian/overmend_*.deb)
echo "deb-smoke: built $deb ($(du -k "$deb" | cut -f1) kB)"
contents=$(dpkg-deb --contents "$deb")
for f in ./usr/bin/overmend ./usr/share/man/man1/overmend.1 ./usr/share/man/man1/overmend-merge.1 \
  ./usr/share/bash-completion/completions/overmend ./usr/share/zsh/vendor-completions/_overmend \
  ./usr/share/fish/vendor_completions.d/overmend.fish; do
  # cargo-deb compresses man pages.
  grep -qE " ${f}(\.gz)?\$" <<<"$contents" || { echo "deb-smoke: $f missing from $deb" >&2; exit 1; }
done
depends=$(dpkg-deb --field "$deb" Depends)
echo "deb-smoke: Depends: $depends"
# Every linked library's package must be named (the binary in the package, before install).
# (No `| head` or `grep -q` inside pipelines: under pipefail their early exit can fail them.)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
dpkg-deb -x "$deb" "$tmp/root"
names=" $(tr ',' '\n' <<<"$depends" | awk '{printf "%s ", $1}')"
for lib in $(objdump -p "$tmp/root/usr/bin/overmend" | awk '/NEEDED/{print $2}'); do
  case "$lib" in ld-linux*) continue ;; esac
  path=$(ldconfig -p | awk -v l="$lib" '$1 == l && /x86-64/ {print $NF}' | awk 'NR == 1')
  # Merged /usr: dpkg knows the file under one of the two names.
  pkg=$(dpkg -S "$path" 2>/dev/null | awk -F: 'NR == 1 {print $1}' || true)
  [ -n "$pkg" ] || pkg=$(dpkg -S "$(readlink -f "$path")" 2>/dev/null | awk -F: 'NR == 1 {print $1}' || true)
  [ -n "$pkg" ] || { echo "deb-smoke: no package owns $lib ($path)" >&2; exit 1; }
  case "$names" in
    *" $pkg "*) echo "deb-smoke: links $lib from $pkg: in Depends" ;;
    *) echo "deb-smoke: $lib (package $pkg) is linked but not in Depends" >&2; exit 1 ;;
  esac
done

sudo=""
if [ "$(id -u)" -ne 0 ]; then
  if sudo -n true 2>/dev/null; then sudo="sudo -n"; else
    echo "deb-smoke: not root and no password-less sudo: package built and inspected, not installed"
    exit 0
  fi
fi
# One install at a time on a shared machine; apt waits for another apt's lock.
exec 9>/tmp/overmend-deb-smoke.lock
flock 9
$sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq -o DPkg::Lock::Timeout=600 "./$deb"
cleanup() {
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get remove -y -qq -o DPkg::Lock::Timeout=600 overmend || true
  rm -rf "$tmp"
}
trap cleanup EXIT
version=$(/usr/bin/overmend --version)
want="overmend $(awk -F'"' '/^version = /{print $2; exit}' Cargo.toml)"
[ "$version" = "$want" ] || { echo "deb-smoke: --version says '$version', want '$want'" >&2; exit 1; }
for page in overmend overmend-merge overmend-check overmend-convert overmend-selftest; do
  [ "$(zcat "/usr/share/man/man1/$page.1.gz" | grep -c '^\.SH OPTIONS')" = 1 ] \
    || { echo "deb-smoke: man page $page.1.gz missing or empty" >&2; exit 1; }
done
grep -q -- '--max-memory' /usr/share/bash-completion/completions/overmend
# Every kernel (CGAL, TetGen, native) from the installed binary and its shared libraries.
/usr/bin/overmend selftest
dpkg-query -W -f='${Depends}\n' overmend | grep -q 'libtet1.5' \
  || { echo "deb-smoke: Depends does not name libtet1.5" >&2; exit 1; }
f=tests/fixtures/naca0012
/usr/bin/overmend merge "$f/naca0012_background.msh" "$f/naca0012_nearbody.msh" \
  -o "$tmp/merged.vtu" --report "$tmp/report.json" --threads 2 --max-memory 1G --quiet
/usr/bin/overmend check "$tmp/merged.vtu" | tee "$tmp/check.txt" | tail -1
grep -q "^valid: yes" "$tmp/check.txt"
grep -q '"cells"' "$tmp/report.json"
echo "deb-smoke: OK in $(( $(date +%s) - start )) s"
