#!/usr/bin/env bash
# vcan-guest.sh: run one command where SocketCAN's vcan0 exists, on a machine whose kernel has no
# CAN (or where creating vcan0 needs rights you do not want to use). It boots Debian's stock
# kernel (can, can-raw and vcan are modules of it) in a small qemu guest with a busybox
# initramfs, shows it this machine's / read-only over 9p (so the guest runs the same Python and
# the same .venv), this folder read-write, brings vcan0 up and runs the command there. The
# command's output is the console's; its exit status is this script's.
#
#   bash scripts/vcan-guest.sh setup             install qemu etc. (apt), unpack the kernel, build the initramfs
#   bash scripts/vcan-guest.sh run CMD [ARG...]  run CMD in the guest (sets up first when needed)
#   bash scripts/vcan-guest.sh check             set up, then show vcan0 in the guest
#
# Debian-like machines, as root (apt-get, and qemu reading all of /). Environment:
#   PMSM_VCAN_CACHE  kernel and initramfs (default /var/cache/pmsm-hil/vcan-guest)
#   PMSM_VCAN_ACCEL  kvm or tcg (default: kvm when the CPU has vmx/svm and /dev/kvm opens,
#                    else tcg, software emulation: 15-40x slower, right for behaviour, not timing)
#   PMSM_VCAN_CPUS (2)  PMSM_VCAN_MEM (2G)  PMSM_VCAN_TIMEOUT (1800 s)
#   PMSM_VCAN_ENV    names of variables passed into the guest (default "CI")
# Exit status: CMD's; 2 bad usage or a set-up that failed; 124 the guest timed out; 125 the guest
# ended without reporting CMD's status.
set -euo pipefail

CACHE=${PMSM_VCAN_CACHE:-/var/cache/pmsm-hil/vcan-guest}
say() { echo "vcan-guest: $*" >&2; }
die() { say "$*"; exit 2; }

# what the guest's kernel loads: virtio, 9p and overlayfs for the shared files; raw CAN, its
# broadcast manager (python-can's send_periodic) and vcan
MODULES="virtio_pci 9pnet_virtio 9p overlay can_raw can_bcm vcan"

kernel_image() { ls "$CACHE"/kernel/boot/vmlinuz-* 2> /dev/null | head -n 1; }
# the initramfs is named by what goes into it: a change of the modules or of /init builds a new one
initramfs() { echo "$CACHE/initramfs-$( (echo "$MODULES"; guest_init) | sha256sum | cut -c1-12).gz"; }

install_packages() {
    local pkg missing=()
    for pkg in qemu-system-x86 busybox-static kmod iproute2; do
        dpkg-query -W -f='${Status}' "$pkg" 2> /dev/null | grep -q "ok installed" || missing+=("$pkg")
    done
    if [ ${#missing[@]} -gt 0 ]; then
        command -v apt-get > /dev/null || die "needs apt-get to install ${missing[*]}"
        say "installing ${missing[*]}"
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" > /dev/null
    fi
}

unpack_kernel() {
    [ -n "$(kernel_image)" ] && return 0
    local pkg tmp
    apt-get update -qq
    # linux-image-amd64 is the metapackage; its first dependency is the versioned image
    pkg=$(apt-cache depends linux-image-amd64 | sed -n 's/^ *Depends: \(linux-image-[0-9][^ ]*\)$/\1/p' | head -n 1)
    [ -n "$pkg" ] || die "apt knows no linux-image-amd64 (is this Debian-like, amd64?)"
    tmp=$(mktemp -d)
    chmod 755 "$tmp" # apt downloads as its own user where it can
    (cd "$tmp" && apt-get download -qq "$pkg" > /dev/null)
    rm -rf "$CACHE/kernel"
    dpkg-deb -x "$tmp"/*.deb "$CACHE/kernel"
    rm -rf "$tmp" "$CACHE"/initramfs-*.gz
    say "kernel $pkg unpacked"
}

# /init of the guest: load the modules, mount / (read-only, 9p) with writable overlays on the
# folders programs write to, the read-write share, then hand over to the job script.
guest_init() {
    cat << 'EOF'
#!/bin/busybox sh
/bin/busybox --install -s /bin
export PATH=/bin
mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs devtmpfs /dev
for m in $(cat /modules/load-order); do insmod "/modules/$m" || echo "vcan-guest: insmod $m failed"; done
P9=trans=virtio,version=9p2000.L,msize=524288,access=any
mount -t 9p -o ro,cache=loose,$P9 root /root-fs || { echo "vcan-guest: cannot mount the host's /"; poweroff -f; }
mount -t tmpfs -o mode=0755 tmpfs /root-fs/run
mkdir -p /root-fs/run/job /root-fs/run/overlay
mount -t 9p -o $P9 job /root-fs/run/job
for d in tmp var/tmp root; do
    [ -d "/root-fs/$d" ] || continue
    w=/root-fs/run/overlay/$(echo "$d" | tr / -)
    mkdir -p "$w/upper" "$w/work"
    mount -t overlay overlay -o "lowerdir=/root-fs/$d,upperdir=$w/upper,workdir=$w/work" "/root-fs/$d"
done
chmod 1777 /root-fs/tmp /root-fs/var/tmp
share=$(cat /root-fs/run/job/share)
[ -n "$share" ] && mount -t 9p -o $P9 share "/root-fs$share"
mkdir -p /dev/shm /dev/pts
mount -t tmpfs tmpfs /dev/shm
mount -t devpts devpts /dev/pts
for f in proc sys dev; do mount --move "/$f" "/root-fs/$f"; done
exec switch_root /root-fs /bin/bash /run/job/job.sh
EOF
}

build_initramfs() {
    [ -s "$(initramfs)" ] && return 0
    local kimg kver tree
    kimg=$(kernel_image)
    kver=${kimg##*/vmlinuz-}
    depmod -b "$CACHE/kernel" "$kver"
    tree=$(mktemp -d)
    mkdir -p "$tree"/{bin,dev,proc,sys,root-fs,modules}
    cp "$(command -v busybox)" "$tree/bin/busybox"
    # each module once, dependencies first, as modprobe would load them
    # shellcheck disable=SC2086 # one word per module
    modprobe -d "$CACHE/kernel" -S "$kver" --show-depends -a $MODULES |
        awk '$1 == "insmod" && !seen[$2]++ { print $2 }' |
        while read -r ko; do
            cp "$ko" "$tree/modules/"
            basename "$ko" >> "$tree/modules/load-order"
        done
    guest_init > "$tree/init"
    chmod 755 "$tree/init"
    rm -f "$CACHE"/initramfs-*.gz
    (cd "$tree" && find . | busybox cpio -o -H newc 2> /dev/null | gzip -1 > "$CACHE/initramfs.part")
    mv "$CACHE/initramfs.part" "$(initramfs)"
    rm -rf "$tree"
    say "initramfs built for $kver"
}

setup() {
    [ "$(id -u)" = 0 ] || die "run as root (apt-get, and qemu must read all of / to share it)"
    mkdir -p "$CACHE"
    install_packages
    unpack_kernel
    build_initramfs
}

choose_accel() {
    if [ -n "${PMSM_VCAN_ACCEL:-}" ]; then
        case "$PMSM_VCAN_ACCEL" in kvm | tcg) echo "$PMSM_VCAN_ACCEL" ;; *) die "PMSM_VCAN_ACCEL must be kvm or tcg" ;; esac
    elif grep -qw -e vmx -e svm /proc/cpuinfo && [ -r /dev/kvm ] && [ -w /dev/kvm ]; then
        echo kvm
    else
        echo tcg
    fi
}

run() {
    [ $# -gt 0 ] || die "run: which command?"
    [ -n "$(kernel_image)" ] && [ -s "$(initramfs)" ] || setup
    local job share accel rc var
    share=$PWD
    [ "$share" = / ] && share=""
    accel=$(choose_accel)
    job=$(mktemp -d)
    trap 'rm -rf "$job"' EXIT
    echo "$share" > "$job/share"
    {
        echo 'export PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin HOME=/root LANG=C.UTF-8'
        for var in ${PMSM_VCAN_ENV-CI}; do
            [ -n "${!var+set}" ] && printf 'export %s=%q\n' "$var" "${!var}"
        done
        echo 'ip link set lo up'
        echo 'ip link add dev vcan0 type vcan && ip link set vcan0 up || echo "vcan-guest: vcan0 could not be created"'
        printf 'cd %q || exit 1\n' "$PWD"
        printf '%q ' "$@"
        echo '< /dev/null; echo $? > /run/job/status'
        echo 'sync; /bin/busybox poweroff -f'
    } > "$job/job.sh"
    local share_dev=()
    [ -n "$share" ] && share_dev=(-fsdev "local,id=share,path=$share,security_model=none,multidevs=remap"
        -device virtio-9p-pci,fsdev=share,mount_tag=share)
    say "booting ($accel, ${PMSM_VCAN_CPUS:-2} CPUs, ${PMSM_VCAN_MEM:-2G})"
    set +e
    timeout "${PMSM_VCAN_TIMEOUT:-1800}" qemu-system-x86_64 \
        -machine "q35,accel=$accel" -cpu max -smp "${PMSM_VCAN_CPUS:-2}" -m "${PMSM_VCAN_MEM:-2G}" \
        -nodefaults -no-user-config -display none -no-reboot -monitor none -serial stdio \
        -kernel "$(kernel_image)" -initrd "$(initramfs)" \
        -append "console=ttyS0 quiet loglevel=0 panic=-1 clocksource=tsc tsc=reliable" \
        -fsdev local,id=root,path=/,security_model=none,readonly=on,multidevs=remap \
        -device virtio-9p-pci,fsdev=root,mount_tag=root \
        -fsdev "local,id=job,path=$job,security_model=none" \
        -device virtio-9p-pci,fsdev=job,mount_tag=job \
        "${share_dev[@]}" < /dev/null 2>&1 | tr -d '\r'
    rc=${PIPESTATUS[0]}
    set -e
    [ "$rc" = 124 ] && { say "the guest timed out after ${PMSM_VCAN_TIMEOUT:-1800} s"; exit 124; }
    [ -s "$job/status" ] || { say "the guest ended without the command's status (qemu exit $rc)"; exit 125; }
    exit "$(cat "$job/status")"
}

case "${1:-}" in
    setup) setup ;;
    run) shift; run "$@" ;;
    check) setup; run sh -c 'uname -r; ip -details link show vcan0' ;;
    *) die "usage: $0 setup | run CMD [ARG...] | check" ;;
esac
