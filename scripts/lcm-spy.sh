#!/usr/bin/env bash
# LCM's Java spy (lcm.spy.Spy) on spine's types, with Debian's packages: builds
# spine_types.jar from lcmtypes/*.lcm (lcm-gen -j, javac against liblcm-java's lcm.jar) and
# runs `java -cp … lcm.spy.Spy` directly. Debian's /usr/bin/lcm-spy cannot be used: it passes
# -Xincgc, which Java 17 refuses, and its fixed -cp ignores CLASSPATH.
set -euo pipefail

usage() {
    cat <<'EOF'
Usage: scripts/lcm-spy.sh [--build-only] [-- SPY_ARGS...]

Builds spine's LCM types for Java (once, again when lcmtypes/*.lcm change) and starts LCM's
Java spy on them. The spy is a window: it needs a display (X11 DISPLAY or Wayland); without
one the script builds the jar, says where it is and exits 1. For a terminal spy use
`spine spy`.

  --build-only   build the jar, print its path, do not start the spy
  -h, --help     this text
  SPY_ARGS       passed to lcm.spy.Spy, e.g. --lcm-url='udpm://239.255.76.67:7667?ttl=1'

Needs (Debian): liblcm-java (lcm.jar), liblcm-bin (lcm-gen), a JDK (javac, jar), and for
the spy's charts libjchart2d-java:
  apt-get install liblcm-java liblcm-bin libjchart2d-java default-jdk-headless
Environment: LCM_JAR (default /usr/share/java/lcm.jar), JCHART2D_JAR (default
/usr/share/java/jchart2d.jar), SPINE_JAVA_DIR (where the jar goes; default
${XDG_CACHE_HOME:-~/.cache}/spine/java).
EOF
}

build_only=0
spy_args=()
while (($#)); do
    case "$1" in
        -h | --help) usage; exit 0 ;;
        --build-only) build_only=1 ;;
        --) shift; spy_args+=("$@"); break ;;
        *) spy_args+=("$1") ;;
    esac
    shift
done

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
lcm_jar="${LCM_JAR:-/usr/share/java/lcm.jar}"
jchart_jar="${JCHART2D_JAR:-/usr/share/java/jchart2d.jar}"
out="${SPINE_JAVA_DIR:-${XDG_CACHE_HOME:-$HOME/.cache}/spine/java}"
jar_path="$out/spine_types.jar"

die() { echo "lcm-spy.sh: $*" >&2; exit 1; }
[ -f "$lcm_jar" ] || die "no $lcm_jar (apt-get install liblcm-java, or set LCM_JAR)"
for tool in lcm-gen javac jar java; do
    command -v "$tool" >/dev/null 2>&1 || die "$tool not found (see --help for the packages)"
done

types=("$root"/lcmtypes/*.lcm)
stale=0
[ -f "$jar_path" ] || stale=1
for t in "${types[@]}"; do
    [ "$t" -nt "$jar_path" ] && stale=1
done
if ((stale)); then
    mkdir -p "$out"
    work="$(mktemp -d "$out/build.XXXXXX")"
    trap 'rm -rf "$work"' EXIT
    lcm-gen -j --jpath "$work/src" "${types[@]}" >/dev/null \
        || die "lcm-gen -j failed on $root/lcmtypes"
    mkdir -p "$work/classes"
    find "$work/src" -name '*.java' -print0 | xargs -0 javac -nowarn -cp "$lcm_jar" -d "$work/classes" \
        || die "javac failed on the generated types"
    jar cf "$work/spine_types.jar" -C "$work/classes" . || die "jar failed"
    mv "$work/spine_types.jar" "$jar_path"
    echo "lcm-spy.sh: built $jar_path" >&2
fi

if ((build_only)); then
    echo "$jar_path"
    exit 0
fi
if [ -z "${DISPLAY:-}" ] && [ -z "${WAYLAND_DISPLAY:-}" ]; then
    die "no display (DISPLAY is unset): the Java spy is a window. Types are in $jar_path; \
run this with a display (e.g. ssh -X), or use \`spine spy\` in a terminal"
fi
cp="$jar_path:$lcm_jar"
[ -f "$jchart_jar" ] && cp="$cp:$jchart_jar"
exec java -Djava.net.preferIPv4Stack=true -Xmx128m -ea -cp "$cp" lcm.spy.Spy "${spy_args[@]}"
