// The usmc report: page, type and table style, and the few helpers the report's markup calls.
// usmc writes the report as this template followed by a body that calls #show: report.with(...).
// Compile it with `typst compile report.typ` (figures are in the folder beside it).

#let pass-color = rgb("#2e7d32")
#let fail-color = rgb("#c62828")
#let grey = luma(35%)

#let report(title: "", subject: "", footer: "", body) = {
  set document(title: title, author: "usmc", description: subject, date: none)
  set page(
    paper: "a4",
    margin: (x: 2cm, top: 2cm, bottom: 2.2cm),
    footer: context {
      set text(8pt, fill: grey)
      footer
      h(1fr)
      counter(page).display("1 / 1", both: true)
    },
  )
  set text(font: "Libertinus Serif", size: 10pt, lang: "en")
  set par(justify: true, leading: 0.6em)
  set heading(numbering: "1.1")
  show heading.where(level: 1): it => {
    pagebreak(weak: true)
    set text(15pt)
    block(above: 0pt, below: 0.8em, it)
  }
  show heading.where(level: 2): set text(11.5pt)
  show heading: set block(sticky: true)
  show figure.where(kind: table): set block(breakable: true)
  show figure.caption: set text(8.5pt, fill: grey)
  set figure(gap: 0.5em)
  set table(stroke: (x, y) => if y == 0 { (bottom: 0.7pt) } else { (bottom: 0.2pt + luma(80%)) }, inset: (x: 4pt, y: 3pt))
  show table: set text(8.5pt)
  show table.cell.where(y: 0): strong
  show link: set text(fill: rgb("#1a4f9c"))
  set math.mat(delim: "[")
  set math.equation(numbering: none)
  show math.equation.where(block: true): set block(breakable: true)
  body
}

// A verdict or a result: green when good, red otherwise.
#let good(body) = text(fill: pass-color, weight: "bold", body)
#let bad(body) = text(fill: fail-color, weight: "bold", body)
// A note under a table or figure.
#let note(body) = block(above: 0.4em, below: 0.9em, text(8.5pt, fill: grey, body))
// A long formula, indented, its continuation lines indented further.
#let entry(body) = block(above: 0.8em, below: 0.8em, inset: (left: 1.5em), {
  set text(top-edge: "bounds", bottom-edge: "bounds")
  par(justify: false, leading: 0.5em, hanging-indent: 3em, body)
})
// Figures side by side, two per row, each with its own sub-caption.
#let panels(..items) = grid(columns: (1fr, 1fr), column-gutter: 10pt, row-gutter: 8pt, ..items)
