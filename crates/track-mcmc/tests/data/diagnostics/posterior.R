# The same diagnostics of the committed chains by R's `posterior` (1.4.0, Debian's
# r-cran-posterior), a second, independent implementation.
#
#   apt-get install r-cran-posterior r-cran-jsonlite
#   Rscript posterior.R            # reads chains.json, writes reference_posterior.json
#
# posterior takes a draws x chains matrix. Its ESS capping warnings are silenced.
suppressMessages(library(posterior))
library(jsonlite)

probs <- c(0.05, 0.25, 0.5, 0.75, 0.95)
num <- function(v) {
  v <- as.numeric(v)
  if (is.na(v)) "null" else formatC(v, digits = 17, format = "g")
}
arr <- function(vs) paste0("[", paste(vapply(vs, num, ""), collapse = ", "), "]")

input <- fromJSON("chains.json", simplifyVector = FALSE)
rows <- character(0)
for (case in input$cases) {
  x <- do.call(cbind, lapply(case$chains, function(ch) as.numeric(unlist(ch))))
  q <- function(f) suppressWarnings(f(x))
  fields <- c(
    mean = num(mean(x)), sd = num(sd(as.vector(x))),
    rhat = num(q(rhat)), ess_bulk = num(q(ess_bulk)), ess_tail = num(q(ess_tail)),
    ess_mean = num(q(ess_mean)), ess_sd = num(q(ess_sd)),
    mcse_mean = num(q(mcse_mean)), mcse_sd = num(q(mcse_sd)),
    ess_quantile = arr(suppressWarnings(ess_quantile(x, probs))),
    mcse_quantile = arr(suppressWarnings(mcse_quantile(x, probs)))
  )
  body <- paste0('     "', names(fields), '": ', fields, collapse = ",\n")
  rows <- c(rows, paste0('    {"name": "', case$name, '",\n', body, "}"))
}
out <- paste0(
  '{\n  "implementation": "R posterior ', as.character(packageVersion("posterior")),
  " (", R.version.string, ')",\n',
  '  "calls": "posterior::{rhat,ess_bulk,ess_tail,ess_mean,ess_sd,mcse_mean,mcse_sd}(x), ',
  'ess_quantile(x, probs), mcse_quantile(x, probs), x a draws x chains matrix",\n',
  '  "quantile_probs": ', arr(probs), ',\n  "cases": [\n',
  paste(rows, collapse = ",\n"), "\n  ]\n}\n")
writeLines(out, "reference_posterior.json", sep = "")
