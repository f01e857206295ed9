#!/bin/sh
# Regenerates docs/tradeoff.md and docs/stability/*: runs every sweep below with the release
# binary (about 20 minutes on 2 cores), then assembles the page from each sweep's sweep.md and the
# hand-written reading beside it (docs/tradeoff/NAME/reading.md). Run from the repository root.
set -eu
S=${SLURRY:-target/release/slurry}
$S sweep settling-disk --vary domain.spacing=0.0002,0.000125,0.0001,0.0000666667 \
  --vary coupling.method=imb,ibm --vary coupling.markers=10,20,null \
  --out docs/tradeoff/settling-disk
$S sweep packed-bed --vary domain.spacing=0.0002,0.0001 --vary time.tau=0.55,0.6,0.8,1.0 \
  --vary fluid.collision=bgk,trt,mrt --series fluid.collision --out docs/tradeoff/packed-bed
$S sweep channel-migration --set time.duration=0.0025 --vary coupling.method=imb,ibm \
  --vary coupling.markers=24,null --vary fluid.collision=bgk,trt,mrt --reference finest \
  --out docs/tradeoff/channel-migration
$S sweep settling-disk --vary fluid.precision=f64,f32 --vary coupling.method=imb,ibm \
  --vary domain.spacing=0.0002,0.0001 --series fluid.precision \
  --out docs/tradeoff/precision-settling-disk
$S sweep packed-bed --vary fluid.precision=f64,f32 --vary domain.spacing=0.0002,0.0001 \
  --set time.tau=0.6 --series fluid.precision --out docs/tradeoff/precision-packed-bed
$S sweep shear-layer \
  --vary fluid.viscosity=3.3333e-8,3.3333e-7,3.3333e-6,1e-5,3.3333e-5,1e-4 \
  --vary fluid.initial.velocity=0.03,0.06,0.1,0.15,0.2 --vary fluid.collision=bgk,trt,mrt \
  --series fluid.collision --reference finest --map fluid.viscosity,fluid.initial.velocity \
  --out docs/stability/shear-layer
$S sweep channel-migration --set time.duration=0.001 --vary time.tau=0.50001,0.50003,0.5001 \
  --vary 'fluid.body_force=[375,0],[1500,0],[6000,0]' --vary fluid.collision=bgk,trt,mrt \
  --series fluid.collision --reference finest --map time.tau,fluid.body_force \
  --out docs/stability/channel-migration
# The maps' error columns mean nothing (no reference applies): keep their tables and data only.
rm -f docs/stability/*/sweep.md docs/stability/*/tradeoff.svg
{
  cat docs/tradeoff/intro.md
  for n in settling-disk packed-bed channel-migration precision-settling-disk \
    precision-packed-bed; do
    echo
    case $n in precision-*) title='### storage precision: ' ;; *) title='### ' ;; esac
    sed "s#](tradeoff.svg)#](tradeoff/$n/tradeoff.svg)#; s/^## /$title/" "docs/tradeoff/$n/sweep.md"
    echo
    cat "docs/tradeoff/$n/reading.md"
  done
} > docs/tradeoff.md
