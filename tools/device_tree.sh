#!/usr/bin/env bash
# Keep docs/results/ (the reported runs' policies: ~38 MiB of a ~44 MiB tree on 2026-12-22) off the device
# calls while a device session runs, so that the GPU bundle travels in two calls instead of six.
#
#   tools/device_tree.sh slim      # before the first device call
#   tools/device_tree.sh restore   # right after the last one, before any commit
#   tools/device_tree.sh status    # which state the checkout is in, and what a call would carry
#
# A device call carries the tracked files and the untracked files that git does not ignore (64 MiB in all,
# the bundle part included). `slim` drops docs/results/ from the index (`git rm -r --cached`: the files stay
# on disk, unchanged) and ignores it in .git/info/exclude, so it is neither tracked nor untracked-not-ignored;
# `restore` puts the index back (`git reset`) and removes the exclude line. Nothing is committed either way,
# and `slim` refuses to run over staged changes, so `restore` gives back exactly the index it found. A
# training call does not read docs/results/ (it writes its runs under runs/gpu/ and $OUT).
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
ex="$(git rev-parse --git-dir)/info/exclude"
mark="# tools/device_tree.sh slim (gitignore has no trailing comments: the pattern is the next line)"
line="/docs/results/"
tree_mib() { git ls-files -z | xargs -0 stat -c %s 2>/dev/null | awk '{s+=$1} END {printf "%.1f", s/1048576}'; }
case ${1:-status} in
  slim)
    if grep -qxF "$mark" "$ex" 2>/dev/null; then echo "device_tree: already slim (tree $(tree_mib) MiB)"; exit 0; fi
    if ! git diff --cached --quiet; then
      echo "device_tree: the index has staged changes; commit or unstage them first (restore would drop them)" >&2
      exit 2
    fi
    mkdir -p "$(dirname "$ex")" && printf '%s\n%s\n' "$mark" "$line" >>"$ex"
    git rm -r -q --cached docs/results
    echo "device_tree: slim: docs/results/ untracked and ignored for device calls; tree now $(tree_mib) MiB." \
      "Run 'tools/device_tree.sh restore' before committing."
    ;;
  restore)
    if [[ -f $ex ]]; then grep -vxF -e "$mark" -e "$line" "$ex" >"$ex.tmp" || true; mv "$ex.tmp" "$ex"; fi
    git reset -q -- docs/results
    echo "device_tree: restored; tree $(tree_mib) MiB; git status:"; git status --short | head -5
    ;;
  status)
    if grep -qxF "$mark" "$ex" 2>/dev/null; then echo "slim"; else echo "full"; fi
    echo "untracked, not ignored (travels too): $(git status --short --untracked-files=all | grep -c '^??')"
    echo "tracked tree: $(tree_mib) MiB"
    ;;
  *) echo "usage: tools/device_tree.sh slim|restore|status" >&2; exit 2 ;;
esac
