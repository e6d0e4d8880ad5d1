# JAGS on the range-bearing track of crates/track-mcmc/examples/particle_vs_jags.rs
# (issue 17's comparison; not part of CI or the tests).
#
#   Rscript docs/jags/range_bearing.R DIR
#
# reads DIR/data.R (written by the example's `write`), runs 4 chains of 1000 adaptation +
# 1000 burn-in + 10 000 kept iterations (the JAGS reference setting of issue 3), and
# writes DIR/draws.csv (chain, px at t_p) and DIR/time.txt (CPU seconds, user + system,
# of the whole run, compilation and adaptation included; on a shared machine the wall
# time measures the other processes). Needs Debian's jags and r-cran-rjags.
suppressMessages(library(rjags))
args <- commandArgs(trailingOnly = TRUE)
dir <- if (length(args) >= 1) args[1] else "."
source(file.path(dir, "data.R"))

model <- "
model {
  x[1:4, 1] ~ dmnorm(m0, inverse(P0))
  Qinv <- inverse(Q)
  for (k in 1:n) {
    mu[1:4, k] <- Tm %*% x[1:4, k]
    x[1:4, k + 1] ~ dmnorm(mu[1:4, k], Qinv)
    r_mean[k] <- sqrt(x[1, k + 1]^2 + x[2, k + 1]^2)
    # atan2(p2, p1) from arctan and step: JAGS has no atan2. The track's bearing stays
    # away from the +-pi cut, so no wrapping is needed in the likelihood.
    b_mean[k] <- arctan(x[2, k + 1] / x[1, k + 1]) +
      3.141592653589793 * (1 - step(x[1, k + 1])) * (2 * step(x[2, k + 1]) - 1)
    range[k] ~ dnorm(r_mean[k], 1 / range_sd^2)
    bearing[k] ~ dnorm(b_mean[k], 1 / bearing_sd^2)
  }
}"

data <- list(n = n, Tm = Tm, Q = Q, m0 = m0, P0 = P0, range_sd = range_sd,
             bearing_sd = bearing_sd, range = range, bearing = bearing)
# Initial paths: drawn around the UKF-RTS smoother's means with its standard deviations
# (x_init, x_init_sd from the example), independently per chain: JAGS starts where the
# posterior is, as PGAS's x_0 proposal does.
inits <- lapply(1:4, function(ch) {
  set.seed(100 + ch)
  x <- x_init + x_init_sd * matrix(rnorm(length(x_init)), 4)
  list(x = x, .RNG.name = "base::Mersenne-Twister", .RNG.seed = ch)
})

cpu <- function() { p <- proc.time(); p[["user.self"]] + p[["sys.self"]] }
start <- cpu()
wall <- proc.time()[["elapsed"]]
jm <- jags.model(textConnection(model), data = data, inits = inits, n.chains = 4,
                 n.adapt = 1000, quiet = TRUE)
update(jm, 1000)
s <- coda.samples(jm, paste0("x[1,", n + 1, "]"), n.iter = 10000)
seconds <- cpu() - start
wall <- proc.time()[["elapsed"]] - wall

draws <- do.call(rbind, lapply(seq_along(s), function(ch)
  data.frame(chain = ch, px = as.numeric(s[[ch]][, 1]))))
write.csv(draws, file.path(dir, "draws.csv"), row.names = FALSE, quote = FALSE)
writeLines(format(seconds, digits = 6), file.path(dir, "time.txt"))
cat(sprintf("rjags %s: %.1f CPU s (wall %.1f s), coda effectiveSize %.0f, R-hat %.3f\n",
            as.character(packageVersion("rjags")), seconds, wall,
            effectiveSize(s)[[1]], gelman.diag(s)$psrf[1, 1]))
