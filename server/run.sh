#!/bin/sh
# run.sh - `make run`: tripwattd on 127.0.0.1:8080 with ./var/tripwatt.db
# (--no-auth), a few synthetic demo trips when the database has none, curl
# commands to try; the daemon stays in the foreground (Ctrl-C stops it).
# Environment: TRIPWATT_LISTEN, TRIPWATT_DB, ... as for tripwattd.
set -eu
cd "$(dirname "$0")/.."
listen=${TRIPWATT_LISTEN:-127.0.0.1:8080}
db=${TRIPWATT_DB:-./var/tripwatt.db}
url="http://$listen"
export TRIPWATT_SERVER="$url"

bin/tripwattd --listen "$listen" --db "$db" --no-auth &
pid=$!
trap 'kill -TERM $pid 2>/dev/null; wait $pid; exit 0' INT TERM

# wait for /healthz
i=0
until curl -fs "$url/healthz" >/dev/null 2>&1; do
    i=$((i + 1))
    if [ $i -gt 100 ] || ! kill -0 $pid 2>/dev/null; then
        echo "run.sh: tripwattd did not come up on $listen" >&2
        exit 1
    fi
    sleep 0.1
done

if curl -fs "$url/v1/trips?limit=1" | grep -q '"items":\[\]'; then
    echo "run.sh: empty database: uploading demo trips" >&2
    tmp=$(mktemp -d)
    for spec in "city 20 1" "city 35 2" "highway 25 3" "highway 40 4"; do
        set -- $spec
        bin/tripwatt synth --kind "$1" --minutes "$2" --seed "$3" > "$tmp/$1-$3.csv"
        bin/tripwatt upload "$tmp/$1-$3.csv" --payload-kg 85 --label "demo $1 $2 min" >/dev/null
    done
    rm -rf "$tmp"
fi

cat <<EOT

tripwattd is running on $url (database $db). Try:

  curl -s $url/healthz
  curl -s '$url/v1/trips?limit=5'
  curl -s $url/v1/trips/1
  curl -s '$url/v1/trips/1/series?step=60'
  curl -s -H 'Accept: text/csv' '$url/v1/trips/1/series?step=60'
  curl -s '$url/v1/fleet/summary?group_by=day'
  bin/tripwatt synth --kind city --minutes 10 --seed 9 > /tmp/trip.csv
  curl -s -H 'Content-Type: text/csv' --data-binary @/tmp/trip.csv '$url/v1/trips?vehicle=roam-air&payload_kg=85'
  curl -s $url/v1/jobs/1
  curl -s $url/metrics
  bin/tripwatt trips          (client commands use TRIPWATT_SERVER=$url)

Ctrl-C stops the daemon.
EOT
wait $pid
