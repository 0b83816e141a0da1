//! Derives for radarflow stages.
//!
//! - `#[derive(Params)]` on a struct with named fields: each field is one
//!   parameter of the plugin. Its doc comment is the parameter's doc, its type
//!   gives the kind, and `#[param(...)]` adds the rest:
//!   `default = EXPR` (absent: required), `range = LO..=HI`, `unit = "m"`,
//!   `choices = ["a", "b"]`, `positive`, `odd`, `check = path::to_fn`
//!   (`fn(&T) -> Result<(), String>`), `name = "loop"` (when the key is not
//!   the field's name). A field marked `#[param(flatten)]` is itself a
//!   `ParamSet` (params several stages share): its params are spliced in at
//!   the field's place. It implements `radarflow_core::stage::ParamSet`.
//! - `#[derive(Ports)]` on a struct whose fields are
//!   `radarflow_core::stage::Port`: each field marked `#[input(...)]` or
//!   `#[output(...)]` is one port, its doc comment the port's doc, with
//!   `schema = EXPR` (default: any message) and `name = "in"` (when the port's
//!   name is not the field's). It implements `radarflow_core::stage::PortSet`,
//!   whose `PORTS` constant holds the handles a stage uses instead of strings.
//!
//! The generated code names `::radarflow_core`, so a crate using the derives
//! depends on `radarflow-core` under that name.

use proc_macro::TokenStream;
use proc_macro2::{Span, TokenStream as TokenStream2};
use quote::quote;
use syn::parse::Parser;
use syn::punctuated::Punctuated;
use syn::{
    Attribute, Data, DeriveInput, Expr, ExprLit, ExprRange, Fields, Ident, Lit, LitStr, Meta,
    RangeLimits, Token, parse_macro_input,
};

/// Derives `radarflow_core::stage::ParamSet`: see the crate documentation.
#[proc_macro_derive(Params, attributes(param))]
pub fn derive_params(input: TokenStream) -> TokenStream {
    let input = parse_macro_input!(input as DeriveInput);
    params_impl(&input)
        .unwrap_or_else(syn::Error::into_compile_error)
        .into()
}

/// Derives `radarflow_core::stage::PortSet`: see the crate documentation.
#[proc_macro_derive(Ports, attributes(input, output))]
pub fn derive_ports(input: TokenStream) -> TokenStream {
    let input = parse_macro_input!(input as DeriveInput);
    ports_impl(&input)
        .unwrap_or_else(syn::Error::into_compile_error)
        .into()
}

/// The named fields of a struct, or an error pointing at what is not one.
fn named_fields<'a>(
    input: &'a DeriveInput,
    derive: &str,
) -> syn::Result<&'a Punctuated<syn::Field, Token![,]>> {
    match &input.data {
        Data::Struct(s) => match &s.fields {
            Fields::Named(f) => Ok(&f.named),
            Fields::Unit => Err(syn::Error::new_spanned(
                &input.ident,
                format!(
                    "#[derive({derive})] needs a struct with named fields; a unit struct has none (use `()` for no params)"
                ),
            )),
            Fields::Unnamed(_) => Err(syn::Error::new_spanned(
                &input.ident,
                format!(
                    "#[derive({derive})] needs named fields: each field is one {}",
                    if derive == "Params" {
                        "parameter"
                    } else {
                        "port"
                    }
                ),
            )),
        },
        _ => Err(syn::Error::new_spanned(
            &input.ident,
            format!("#[derive({derive})] works on structs only"),
        )),
    }
}

/// The doc comment of an item, its lines trimmed and joined with spaces.
fn doc_of(attrs: &[Attribute]) -> String {
    let mut lines = Vec::new();
    for a in attrs {
        if let Meta::NameValue(nv) = &a.meta
            && nv.path.is_ident("doc")
            && let Expr::Lit(ExprLit {
                lit: Lit::Str(s), ..
            }) = &nv.value
        {
            lines.push(s.value().trim().to_string());
        }
    }
    lines.join(" ").trim().to_string()
}

/// The key of a field: its identifier without a raw `r#` prefix.
fn key_of(ident: &Ident) -> String {
    let s = ident.to_string();
    s.strip_prefix("r#").unwrap_or(&s).to_string()
}

/// What `#[param(...)]` said about one field.
#[derive(Default)]
struct ParamAttrs {
    name: Option<LitStr>,
    default: Option<Expr>,
    range: Option<(Expr, Expr)>,
    unit: Option<LitStr>,
    choices: Vec<LitStr>,
    positive: bool,
    odd: bool,
    flatten: bool,
    check: Option<syn::Path>,
}

fn parse_param_attrs(attrs: &[Attribute]) -> syn::Result<ParamAttrs> {
    let mut out = ParamAttrs::default();
    for a in attrs.iter().filter(|a| a.path().is_ident("param")) {
        let metas = a.parse_args_with(Punctuated::<Meta, Token![,]>::parse_terminated)?;
        for m in metas {
            let key = m
                .path()
                .get_ident()
                .map(Ident::to_string)
                .unwrap_or_default();
            match (key.as_str(), &m) {
                ("positive", Meta::Path(_)) => out.positive = true,
                ("odd", Meta::Path(_)) => out.odd = true,
                ("flatten", Meta::Path(_)) => out.flatten = true,
                ("name", Meta::NameValue(nv)) => out.name = Some(lit_str(&nv.value)?),
                ("unit", Meta::NameValue(nv)) => out.unit = Some(lit_str(&nv.value)?),
                ("default", Meta::NameValue(nv)) => out.default = Some(nv.value.clone()),
                ("check", Meta::NameValue(nv)) => match &nv.value {
                    Expr::Path(p) => out.check = Some(p.path.clone()),
                    e => {
                        return Err(syn::Error::new_spanned(
                            e,
                            "`check` takes a function path: `check = my_check`",
                        ));
                    }
                },
                ("range", Meta::NameValue(nv)) => match &nv.value {
                    Expr::Range(ExprRange {
                        start: Some(lo),
                        limits: RangeLimits::Closed(_),
                        end: Some(hi),
                        ..
                    }) => out.range = Some(((**lo).clone(), (**hi).clone())),
                    e => {
                        return Err(syn::Error::new_spanned(
                            e,
                            "`range` takes an inclusive range: `range = 0.0..=1.0`",
                        ));
                    }
                },
                ("choices", Meta::NameValue(nv)) => match &nv.value {
                    Expr::Array(arr) => {
                        for e in &arr.elems {
                            out.choices.push(lit_str(e)?);
                        }
                    }
                    e => {
                        return Err(syn::Error::new_spanned(
                            e,
                            "`choices` takes an array of strings: `choices = [\"a\", \"b\"]`",
                        ));
                    }
                },
                _ => {
                    return Err(syn::Error::new_spanned(
                        &m,
                        "unknown #[param] setting; expected one of: default = .., range = LO..=HI, unit = \"..\", \
                         choices = [..], positive, odd, check = fn_path, name = \"..\", flatten",
                    ));
                }
            }
        }
    }
    Ok(out)
}

fn lit_str(e: &Expr) -> syn::Result<LitStr> {
    match e {
        Expr::Lit(ExprLit {
            lit: Lit::Str(s), ..
        }) => Ok(s.clone()),
        e => Err(syn::Error::new_spanned(e, "expected a string literal")),
    }
}

fn params_impl(input: &DeriveInput) -> syn::Result<TokenStream2> {
    let fields = named_fields(input, "Params")?;
    let ident = &input.ident;
    let (impl_g, ty_g, where_g) = input.generics.split_for_impl();
    let rf = quote!(::radarflow_core);
    let mut specs = Vec::new();
    let mut reads = Vec::new();
    let mut names = Vec::new();
    // The specs of the struct in field order: one per own field, a flattened
    // field's all; `own` are the own fields' alone, which `from_params`
    // checks (a flattened struct checks its own).
    let mut parts = Vec::new();
    let mut own = 0usize;
    for f in fields.iter() {
        let field = f.ident.as_ref().expect("named");
        let ty = &f.ty;
        let a = parse_param_attrs(&f.attrs)?;
        if a.flatten {
            let alone = a.name.is_none()
                && a.default.is_none()
                && a.range.is_none()
                && a.unit.is_none()
                && a.choices.is_empty()
                && !a.positive
                && !a.odd
                && a.check.is_none();
            if !alone {
                return Err(syn::Error::new_spanned(
                    f,
                    "`flatten` takes no other #[param] setting: the flattened struct declares its params",
                ));
            }
            parts.push(quote!(<#ty as #rf::stage::ParamSet>::specs()));
            reads.push(quote! {
                #field: <#ty as #rf::stage::ParamSet>::from_params(params)?
            });
            continue;
        }
        let i = own;
        own += 1;
        let key = a.name.as_ref().map_or_else(|| key_of(field), LitStr::value);
        let key_lit = LitStr::new(&key, Span::call_site());
        let doc = LitStr::new(&doc_of(&f.attrs), Span::call_site());
        let mut spec = match &a.default {
            Some(d) => quote! {
                #rf::params::ParamSpec::optional(
                    #key_lit,
                    <#ty as #rf::stage::ParamType>::KIND,
                    #rf::stage::ParamType::to_value(
                        &#rf::stage::ParamDefault::<#ty>::param_default(#d),
                    ),
                    #doc,
                )
            },
            None => quote! {
                #rf::params::ParamSpec::required(#key_lit, <#ty as #rf::stage::ParamType>::KIND, #doc)
            },
        };
        if let Some((lo, hi)) = &a.range {
            spec = quote!(#spec.with_range((#lo) as f64, (#hi) as f64));
        }
        if let Some(u) = &a.unit {
            spec = quote!(#spec.with_unit(#u));
        }
        if !a.choices.is_empty() {
            let c = &a.choices;
            spec = quote!(#spec.with_choices(&[#(#c),*]));
        }
        if a.positive {
            spec = quote!(#spec.with_rule(#rf::params::ParamRule::Positive));
        }
        if a.odd {
            spec = quote!(#spec.with_rule(#rf::params::ParamRule::Odd));
        }
        if let Some(check) = &a.check {
            spec = quote! {
                #spec.with_check(#rf::params::ParamCheck(|v: &#rf::params::ParamValue| {
                    let x = <#ty as #rf::stage::ParamType>::from_value(v, #key_lit)
                        .map_err(|e| e.0)?;
                    #check(&x)
                }))
            };
        }
        specs.push(spec.clone());
        parts.push(quote!(::std::vec![#spec]));
        reads.push(quote! {
            #field: <#ty as #rf::stage::ParamType>::from_value(&values[#i], #key_lit)?
        });
        names.push(key);
    }
    // One name per parameter.
    for (i, n) in names.iter().enumerate() {
        if names[..i].contains(n) {
            return Err(syn::Error::new_spanned(
                &fields[i],
                format!("a second parameter named `{n}`"),
            ));
        }
    }
    Ok(quote! {
        impl #impl_g #rf::stage::ParamSet for #ident #ty_g #where_g {
            fn specs() -> ::std::vec::Vec<#rf::params::ParamSpec> {
                let parts: ::std::vec::Vec<::std::vec::Vec<#rf::params::ParamSpec>> =
                    ::std::vec![#(#parts),*];
                parts.into_iter().flatten().collect()
            }
            fn from_params(
                params: &#rf::params::Params,
            ) -> ::std::result::Result<Self, #rf::params::ParamError> {
                let own: ::std::vec::Vec<#rf::params::ParamSpec> = ::std::vec![#(#specs),*];
                let values = #rf::stage::checked_values(&own, params)?;
                ::std::result::Result::Ok(#ident { #(#reads),* })
            }
        }
    })
}

/// What `#[input(...)]` / `#[output(...)]` said about one field.
struct PortAttrs {
    output: bool,
    name: Option<LitStr>,
    schema: Option<Expr>,
}

fn parse_port_attrs(f: &syn::Field) -> syn::Result<PortAttrs> {
    let mut found: Option<PortAttrs> = None;
    for a in &f.attrs {
        let output = if a.path().is_ident("input") {
            false
        } else if a.path().is_ident("output") {
            true
        } else {
            continue;
        };
        if found.is_some() {
            return Err(syn::Error::new_spanned(
                a,
                "a port is an input or an output, once",
            ));
        }
        let mut p = PortAttrs {
            output,
            name: None,
            schema: None,
        };
        if let Meta::List(list) = &a.meta {
            let metas =
                Punctuated::<Meta, Token![,]>::parse_terminated.parse2(list.tokens.clone())?;
            for m in metas {
                match &m {
                    Meta::NameValue(nv) if nv.path.is_ident("name") => {
                        p.name = Some(lit_str(&nv.value)?)
                    }
                    Meta::NameValue(nv) if nv.path.is_ident("schema") => {
                        p.schema = Some(nv.value.clone())
                    }
                    _ => {
                        return Err(syn::Error::new_spanned(
                            &m,
                            "unknown port setting; expected `schema = EXPR` or `name = \"..\"`",
                        ));
                    }
                }
            }
        }
        found = Some(p);
    }
    found.ok_or_else(|| {
        syn::Error::new_spanned(f, "mark each port field #[input] or #[output] (with `schema = ..` unless it takes any message)")
    })
}

fn ports_impl(input: &DeriveInput) -> syn::Result<TokenStream2> {
    let fields = named_fields(input, "Ports")?;
    let ident = &input.ident;
    let rf = quote!(::radarflow_core);
    let (mut ins, mut outs, mut consts) = (Vec::new(), Vec::new(), Vec::new());
    let mut names: Vec<(bool, String)> = Vec::new();
    for f in fields {
        let field = f.ident.as_ref().expect("named");
        let a = parse_port_attrs(f)?;
        let name = a.name.as_ref().map_or_else(|| key_of(field), LitStr::value);
        if names.contains(&(a.output, name.clone())) {
            return Err(syn::Error::new_spanned(
                f,
                format!("a second port named `{name}`"),
            ));
        }
        names.push((a.output, name.clone()));
        let name_lit = LitStr::new(&name, Span::call_site());
        let doc = LitStr::new(&doc_of(&f.attrs), Span::call_site());
        let schema = a
            .schema
            .clone()
            .map_or_else(|| quote!(#rf::message::PortSchema::any()), |e| quote!(#e));
        let spec = quote!(#rf::plugin::PortSpec::new(#name_lit, #schema, #doc));
        let list = if a.output { &mut outs } else { &mut ins };
        let index = list.len();
        list.push(spec);
        consts.push(quote!(#field: #rf::stage::Port::new(#index, #name_lit)));
    }
    Ok(quote! {
        impl #rf::stage::PortSet for #ident {
            const PORTS: Self = #ident { #(#consts),* };
            fn inputs() -> ::std::vec::Vec<#rf::plugin::PortSpec> {
                ::std::vec![#(#ins),*]
            }
            fn outputs() -> ::std::vec::Vec<#rf::plugin::PortSpec> {
                ::std::vec![#(#outs),*]
            }
        }
    })
}
