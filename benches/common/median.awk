# The median of the numbers in the space-separated `list` (the mean of the middle two for an
# even count); also sets the globals `lo` and `hi` to the least and the greatest. For the bench
# scripts (`awk -f benches/common/median.awk -f <their program>`).
function median(list,    v, n, i, j, t) {
    n = split(list, v, " ")
    for (i = 1; i <= n; i++) for (j = i + 1; j <= n; j++) if (v[j] + 0 < v[i] + 0) { t = v[i]; v[i] = v[j]; v[j] = t }
    lo = v[1]; hi = v[n]
    return n % 2 ? v[(n + 1) / 2] : (v[n / 2] + v[n / 2 + 1]) / 2
}
